"""Shared fixtures: one smoke run of the whole pipeline (simulated data, training, evaluation),
made once per test session and read by the data, learning and pipeline tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ugm import conf
from ugm.train import run


def compose_train(*overrides: str):
    return conf.compose("train", overrides)


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """(root, cfg, run_dir, out) of ``ugm-train experiment=smoke`` under a temporary root."""
    root = tmp_path_factory.mktemp("smoke")
    cfg = compose_train("experiment=smoke", f"paths.root_dir={root}")
    if os.environ.get("UGM_TEST_DATA"):  # reuse simulated data between local test sessions
        cfg.paths.data_dir = os.environ["UGM_TEST_DATA"]
    run_dir = Path(root) / "outputs" / "train" / "tops" / "first"
    run_dir.mkdir(parents=True)
    out = run(cfg, run_dir)
    return root, cfg, run_dir, out


@pytest.fixture(scope="session")
def smoke_shards(smoke_run):
    from ugm.data.selfplay import SelfPlaySet

    out = smoke_run[3]
    data = Path(out["data"])
    splits = {s: sorted((data / s).glob("*.npz")) for s in ("train", "val", "test")}
    return SelfPlaySet(data, splits)

"""The config tree, the garment set cache and the command-line tools."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import compose_train
from ugm.data import make_garment_set
from ugm.garments import CATEGORIES, Garment
from ugm.garments.cli import main as garments_main
from ugm.train import build_phases


@pytest.mark.parametrize("category", CATEGORIES)
def test_config_composes_for_every_category(category):
    cfg = compose_train(f"category={category}")
    assert cfg.category.name == category
    assert set(cfg.data.garments) == {"train", "val", "test", "source", "source_split"}
    assert cfg.data.garments.source is None  # procedural garments unless a directory is given
    for experiment in ("smoke", "cpu", "gpu_quick", "gpu_short", "paper"):
        cfg = compose_train(f"category={category}", f"experiment={experiment}")
        assert cfg.data.garments.train > 0
        phases = {phase.name: phase for phase in build_phases(cfg)}  # every setting is valid
        assert set(phases) == {"cd", "co", "c2f"}
        dense = experiment.startswith("gpu_")  # the GPU profiles' softmax over all negatives
        assert phases["cd"].negatives == phases["co"].negatives == ("all" if dense else "sampled")
        # the paper's profile keeps its constant rate; the others decay it
        assert cfg.trainer.lr_schedule == ("constant" if experiment == "paper" else "cosine")
        for ablation in ("cd", "co", "c2f"):  # an ablation leaves its phase out in every profile
            cfg = compose_train(
                f"category={category}", f"experiment={experiment}", f"ablation=wo_{ablation}"
            )
            assert {p.name for p in build_phases(cfg)} == {"cd", "co", "c2f"} - {ablation}


def test_unknown_category_is_a_clear_error():
    with pytest.raises(Exception, match="jacket"):
        compose_train("category=jacket")


def test_console_script_runner_passes_the_run_dir_and_exits_2_on_bad_input(
    tmp_path, monkeypatch, capfd
):
    from ugm import conf

    seen = []
    monkeypatch.setattr(sys, "argv", ["ugm-x", f"hydra.run.dir={tmp_path / 'run'}", "seed=7"])
    conf.run("train", lambda cfg, run_dir: seen.append((cfg.seed, run_dir)))
    assert seen == [(7, tmp_path / "run")]

    def bad(cfg, run_dir):
        raise FileNotFoundError("ckpt=/nowhere.ckpt: no such file")

    with pytest.raises(SystemExit) as exit_info:
        conf.run("train", bad)
    assert exit_info.value.code == 2
    assert "ERROR] - ckpt=/nowhere.ckpt: no such file" in capfd.readouterr().out  # Hydra's log

    def broken(cfg, run_dir):  # a bug is not bad input: Hydra reports it, status 1
        raise KeyError("a bug")

    with pytest.raises(SystemExit) as exit_info:
        conf.run("train", broken)
    assert exit_info.value.code == 1
    assert "KeyError: 'a bug'" in capfd.readouterr().err


def test_smoke_run_makes_every_output(smoke_run):
    _, cfg, run_dir, out = smoke_run
    assert (run_dir / "garments.png").stat().st_size > 10_000
    assert (run_dir / "correspondence.png").stat().st_size > 10_000
    assert (run_dir / "learning_curve.png").stat().st_size > 10_000
    # the curve holds the validation garments' errors and, beside them, the training garments'
    (*_, last) = torch.load(out["ckpt"], map_location="cpu", weights_only=False)["learning_curve"]
    assert last["ours/deform/mean_error_cm"] > 0 and last["train/ours/deform/mean_error_cm"] > 0
    assert last["train/geometric/all/mean_error_cm"] != last["geometric/all/mean_error_cm"]
    files = sorted((Path(cfg.paths.data_dir) / "garments").glob("*/*.npz"))
    splits = ("train", "val", "test")
    assert len(files) == sum(cfg.data.garments[s] for s in splits) == 6
    assert out["garment_set"].endswith("tops-tiny-gap0.008-v2")
    shards = sorted(Path(out["data"]).glob("*/*.npz"))
    assert len(shards) == 6
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics == out["metrics"]
    for method in ("ours", "untrained", "geometric", "nearest"):
        for kind in ("deform", "object", "object_dense"):
            assert 0 <= metrics[f"{method}/{kind}/acc_5cm"] <= 1
            assert metrics[f"{method}/{kind}/mean_error_cm"] > 0
            assert metrics[f"{method}/{kind}/median_error_cm"] >= 0
    assert metrics["ours/object_dense/queries"] > metrics["ours/object/queries"]
    # even a dozen steps beat the untrained network on held-out garments
    assert metrics["ours/all/mean_error_cm"] < metrics["untrained/all/mean_error_cm"]
    # the same measurement on the training garments, for the generalisation gap
    on_train = json.loads((run_dir / "train_metrics.json").read_text())
    assert on_train == out["train_metrics"] and on_train["ours/deform/queries"] > 0
    # on other garments than the test's (a dozen steps are too few for ours to beat untrained
    # on both; the smoke run measured 19.5 vs 19.1 cm there)
    assert on_train["geometric/all/mean_error_cm"] != metrics["geometric/all/mean_error_cm"]
    assert list((run_dir / "wandb").glob("offline-run-*/run-*.wandb"))
    assert (run_dir / "csv" / "version_0" / "metrics.csv").is_file()


def test_garment_set_resumes_and_splits_by_seed(tmp_path):
    counts = {"train": 3, "val": 1, "test": 2}
    first = make_garment_set("dress", counts, root=tmp_path, resolution="tiny", progress=False)
    seeds = {s: [Garment.load(p).seed for p in first.splits[s]] for s in first.splits}
    assert seeds == {"train": [0, 1, 2], "val": [1_000_000], "test": [2_000_000, 2_000_001]}
    grown = make_garment_set(
        "dress", {**counts, "train": 4}, root=tmp_path, resolution="tiny", progress=False
    )  # more training garments: the same held-out ones
    assert {s: grown.splits[s] for s in ("val", "test")} == {
        s: first.splits[s] for s in ("val", "test")
    }
    kept = first.splits["train"][0].stat().st_mtime_ns
    first.splits["test"][1].unlink()  # as if the run died before its last garment
    again = make_garment_set("dress", counts, root=tmp_path, resolution="tiny", progress=False)
    assert again.splits["test"][1].exists()
    assert again.splits["train"][0].stat().st_mtime_ns == kept  # finished work is kept
    assert again.load("test")[1] == Garment.load(first.splits["test"][1])
    with pytest.raises(ValueError, match="'extra'"):
        make_garment_set("dress", {"extra": 1}, root=tmp_path)
    with pytest.raises(ValueError, match="'train'"):
        make_garment_set("dress", {"train": -1}, root=tmp_path)


def test_garments_cli_draws_a_grid(tmp_path, capsys):
    out = tmp_path / "g.png"
    assert (
        garments_main(
            ["--category", "trousers", "-n", "4", "--resolution", "tiny", "--out", str(out)]
        )
        == 0
    )
    assert out.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out
    assert (
        garments_main(
            [
                "--category",
                "tops",
                "-n",
                "1",
                "--resolution",
                "tiny",
                "--start",
                "0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with pytest.raises(SystemExit):
        garments_main(["-n", "0"])


def test_console_scripts_are_installed(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ugm.garments.cli", "--help"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and "--category" in proc.stdout

"""The config tree, the garment set cache and the command-line tools."""

from __future__ import annotations

import subprocess
import sys

import pytest
from hydra import compose, initialize_config_dir

from ugm.data import make_garment_set
from ugm.garments import CATEGORIES, Garment
from ugm.garments.cli import main as garments_main
from ugm.train import CONF_DIR, run


def compose_train(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=list(overrides))


@pytest.mark.parametrize("category", CATEGORIES)
def test_config_composes_for_every_category(category):
    cfg = compose_train(f"category={category}")
    assert cfg.category.name == category
    assert set(cfg.data.garments) == {"train", "val", "test"}
    for experiment in ("smoke", "cpu", "paper"):
        cfg = compose_train(f"category={category}", f"experiment={experiment}")
        assert cfg.data.garments.train > 0


def test_unknown_category_is_a_clear_error():
    with pytest.raises(Exception, match="jacket"):
        compose_train("category=jacket")


def test_smoke_run_makes_garments_and_picture(tmp_path):
    cfg = compose_train("experiment=smoke", f"paths.root_dir={tmp_path}")
    out = run(cfg, tmp_path / "run")
    assert (tmp_path / "run" / "garments.png").stat().st_size > 10_000
    files = sorted((tmp_path / "data" / "garments").glob("*/*.npz"))
    assert len(files) == sum(cfg.data.garments.values()) == 8
    assert out["garment_set"].endswith("tops-tiny-gap0.008")


def test_garment_set_resumes_and_splits_by_seed(tmp_path):
    counts = {"train": 3, "val": 1, "test": 2}
    first = make_garment_set("dress", counts, root=tmp_path, resolution="tiny", progress=False)
    seeds = {s: [Garment.load(p).seed for p in first.splits[s]] for s in first.splits}
    assert seeds == {"train": [0, 1, 2], "val": [3], "test": [4, 5]}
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

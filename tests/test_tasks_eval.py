"""Each task end to end through the evaluation harness, with the oracle and the random policy,
on coarse garments with the CPU simulator; the example plugin installed and evaluated through
``ugm-evaluate``, killed and resumed. Runs are shared between tests (module fixtures)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from test_sim import SMALL_RACK, cpu_config
from test_tasks import compose_cfg, with_cpu
from ugm.garments import make_garment
from ugm.sim import GarmentSim
from ugm.tasks import Episodes, evaluate, load_task

REPO = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = {
    "success_rate",
    "success_ci_low",
    "success_ci_high",
    "episodes",
    "failed_episodes",
    "success_rule",
}


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("tasks")


def run(root: Path, name: str, *overrides: str) -> tuple[dict, list[dict], Path]:
    cfg = compose_cfg("evaluate", f"paths.root_dir={root}", *overrides)
    run_dir = root / "runs" / name
    summary = evaluate(cfg, run_dir, progress=False)
    lines = (run_dir / "episodes.jsonl").read_text().splitlines()
    return summary, [json.loads(line) for line in lines], run_dir


def check_valid(summary: dict, records: list[dict], run_dir: Path, episodes: int) -> None:
    """A complete evaluation: one record per episode, none failed, a consistent summary, the
    JSON summary and an offline wandb run on disk."""
    assert sorted(r["episode"] for r in records) == list(range(episodes))
    for r in records:
        assert not r["failed"], r["reason"]
        assert isinstance(r["success"], bool) and r["reason"] and r["metrics"]
    assert SUMMARY_KEYS <= set(summary) and summary["episodes"] == episodes
    rate = sum(r["success"] for r in records) / episodes
    assert summary["success_rate"] == rate
    assert summary["success_ci_low"] <= rate <= summary["success_ci_high"]
    on_disk = json.loads((run_dir / "summary.json").read_text())
    assert on_disk["complete"] and on_disk["success_rate"] == rate
    assert len(list((run_dir / "wandb").glob("offline-run-*/run-*.wandb"))) == 1


# tiny garments: on coarser meshes a fling from a crumpled state lands no better than random
UNFOLD = (
    "task=unfold",
    "init=RAND",
    "category.resolution=tiny",
    "task.params.max_flings=1",
    "episodes=2",
    "worlds=1",
)


@pytest.fixture(scope="module")
def unfold_runs(root):
    return {
        policy: run(root, f"unfold-{policy}", *UNFOLD, f"policy={policy}", "gifs=1", "gif_every=8")
        for policy in ("oracle", "random")
    }


def test_unfold_runs_with_oracle_and_random(unfold_runs):
    for summary, records, run_dir in unfold_runs.values():
        check_valid(summary, records, run_dir, 2)
        for r in records:
            assert 0.0 < r["metrics"]["coverage"] < 1.2
            assert r["info"]["flings"] <= 1
            if r["info"]["flings"]:
                assert r["info"]["pairs"][0] in {
                    "shoulders",
                    "sleeve_ends",
                    "bottom_corners",
                    "sleeve_middles",
                }
        assert (run_dir / "rollouts" / "episode_0000.gif").stat().st_size > 10_000
        assert not (run_dir / "rollouts" / "episode_0001.gif").exists()


def test_an_evaluation_with_the_logger_disabled_starts_no_wandb_run(
    unfold_runs, tmp_path, monkeypatch
):
    """logger.mode=disabled: the summary is written and wandb is never imported (a machine
    without wandb, such as a bare GPU image, finishes the evaluation)."""
    _, _, done_dir = unfold_runs["random"]
    run_dir = tmp_path / "run"
    shutil.copytree(done_dir, run_dir, ignore=shutil.ignore_patterns("wandb", "summary.json"))
    monkeypatch.setitem(sys.modules, "wandb", None)  # import wandb now raises
    cfg = compose_cfg(
        "evaluate",
        f"paths.root_dir={done_dir.parents[1]}",
        *UNFOLD,
        "policy=random",
        "gifs=1",
        "gif_every=8",
        "logger.mode=disabled",
    )
    summary = evaluate(cfg, run_dir, progress=False)  # every episode on disk: nothing simulated
    on_disk = json.loads((run_dir / "summary.json").read_text())
    assert summary["episodes"] == 2 and on_disk["complete"] and not on_disk["wandb_logged"]
    assert not (run_dir / "wandb").exists()


def test_every_policy_starts_from_the_same_states(unfold_runs):
    starts = {
        policy: [r["metrics"]["initial_coverage"] for r in records]
        for policy, (_, records, _) in unfold_runs.items()
    }
    assert starts["oracle"] == starts["random"]
    seeds = {
        policy: [r["seed"] for r in records] for policy, (_, records, _) in unfold_runs.items()
    }
    assert seeds["oracle"] == seeds["random"]


@pytest.mark.slow
def test_oracle_beats_random_on_paired_unfold_episodes(root):
    """Issue 11's question on the CPU profile, paired: the same 8 seeded RAND states, flung
    once by the oracle and by the random policy. One fling's outcome turns on chaotic contact
    (a float rounding's difference flips it; docs/benchmarks.md, "Per-colour contact lists"),
    so the fast tier's two episodes decide nothing; these 8 gave oracle - random +0.17 +- 0.10
    coverage on 2026-12-16 (about 6 min on 2 cores), on the test split's old seeds (tops 2-5,
    before each split had its own seed range); not rerun on the new ones. With the task's 3
    flings on the new seeds: oracle 4/8 unfolded, random 0/8 (docs/benchmarks.md)."""
    unfold = [o for o in UNFOLD if not o.startswith("episodes=")] + ["episodes=8", "gifs=0"]
    coverage = {}
    for policy in ("oracle", "random"):
        _, records, _ = run(root, f"unfold8-{policy}", *unfold, f"policy={policy}")
        coverage[policy] = {r["seed"]: r["metrics"]["coverage"] for r in records}
        if policy == "oracle":
            assert any(r["info"]["flings"] for r in records), "no episode needed a fling"
    assert coverage["oracle"].keys() == coverage["random"].keys()
    gain = [coverage["oracle"][s] - coverage["random"][s] for s in coverage["oracle"]]
    assert sum(gain) / len(gain) > 0.0, gain


def test_fold_runs_with_oracle_and_random(root):
    results = {
        policy: run(
            root,
            f"fold-{policy}",
            "task=fold",
            "strategy=left-right",
            "init=FLAT",
            "initial.flat_yaw_deg=0",  # laid at rest as the target fold is, so that the
            "initial.flat_shift=0",  # oracle's fold must be the very same one
            f"policy={policy}",
            "episodes=1",
            "worlds=1",
            "gifs=0",
            "sim.settle_frames=10",
        )
        for policy in ("oracle", "random")
    }
    for summary, records, run_dir in results.values():
        check_valid(summary, records, run_dir, 1)
        m = records[0]["metrics"]
        assert 0.0 <= m["iou"] <= 1.0 and m["keypoint_distance"] >= 0.0
        assert {"mean_iou", "mean_keypoint_distance"} <= set(summary)
        assert "IoU" in records[0]["reason"] and "IoU" in summary["success_rule"]
    # from flat the oracle does exactly what the target fold did
    assert results["oracle"][1][0]["metrics"]["iou"] > 0.95
    assert results["random"][1][0]["metrics"]["iou"] < 0.95


def test_hang_runs_with_oracle_and_random(root):
    # 7 cm edges need a 4.5 cm rod (ugm.sim.sim.ROD_EDGE_RATIO)
    rack = ("task.rack.rod_height=0.8", "task.rack.rod_y=0.3", "task.rack.rod_radius=0.045")
    for policy in ("oracle", "random"):
        summary, records, run_dir = run(
            root,
            f"hang-{policy}",
            "task=hang",
            "init=RAND",
            f"policy={policy}",
            "episodes=1",
            "worlds=1",
            "gifs=0",
            *rack,
        )
        check_valid(summary, records, run_dir, 1)
        m = records[0]["metrics"]
        assert m["held"] in (0.0, 1.0) and m["touching_table"] in (0.0, 1.0)
        by_the_neck = m["hang_point_to_rod"] <= 0.2  # where it ended, m from the rod's axis
        assert records[0]["success"] == (
            m["held"] == 1.0 and m["touching_table"] == 0.0 and by_the_neck
        )
        assert {"hang_rate", "mean_hang_point_to_rod", "mean_rest_speed"} <= set(summary)


def test_hang_succeeds_only_by_the_demonstrated_point():
    """Grasped by the back of the neck (the demonstrated point) or by the hem's middle, a top
    stays on the rod either way; only the first hangs by the neck."""
    g = make_garment("tops", seed=4, resolution="tiny", sleeve_length=0.3)
    sim = GarmentSim([g, g], config=cpu_config(rack=SMALL_RACK))
    episodes = Episodes(sim, category="tops", seeds=[0, 1])
    q = sim.positions()
    by = [g.keypoints["neck_back_center"], g.keypoints["hem_center"]]
    pick = np.stack([q[w][[v]] for w, v in enumerate(by)])  # (2, 1, 3)
    hang = load_task("hang")
    assert all(r.valid for r in hang.act(episodes, 0, pick, None))
    hang.rest(episodes)  # what the harness does before judging
    neck, hem = hang.judge(episodes)
    assert neck.success, neck.reason
    assert hem.metrics["held"] == 1.0 and hem.metrics["touching_table"] == 0.0, hem.reason
    assert not hem.success and "hangs by another place" in hem.reason
    assert neck.metrics["hang_point_to_rod"] <= 0.2 < hem.metrics["hang_point_to_rod"]
    # judged once still as a whole (the judge waits up to task.params.rest_time, 4 s, after the
    # settling; single particles of hanging cloth keep jittering at about 0.1 m/s, its fastest)
    for world, outcome in enumerate((neck, hem)):
        speeds = np.linalg.norm(sim.velocities()[world], axis=1)
        assert speeds.mean() < sim.config.settle_speed
        assert outcome.metrics["rest_speed"] == pytest.approx(speeds.max())


def test_ours_policy_follows_the_demo(root, smoke_run):
    """``policy=ours`` with a checkpoint ugm-train wrote: the demo is recorded on the fly, each
    stage's points come from matching the demo's features against the observation."""
    ckpt = smoke_run[3]["ckpt"]
    summary, records, run_dir = run(
        root,
        "fold-ours",
        "task=fold",
        "strategy=left-right",
        "init=FLAT",
        "policy=ours",
        f"ckpt={ckpt}",
        "episodes=1",
        "worlds=1",
        "gifs=0",
        "observe_points=2000",
        "sim.settle_frames=10",
    )
    check_valid(summary, records, run_dir, 1)
    m = records[0]["metrics"]
    assert 0.0 <= m["iou"] <= 1.0 and m["keypoint_distance"] >= 0.0
    evaluation = json.loads((run_dir / "evaluation.json").read_text())
    assert evaluation["policy"] == "ours" and evaluation["ckpt"] == ckpt
    # filed under the checkpoint's own ablation (an all-phase smoke run), unasked
    assert summary["ablation"] == evaluation["ablation"] == "full"


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    """The example plugin, pip-installed into a directory of its own (the environment is not
    touched); put it on PYTHONPATH to have it."""
    tmp = tmp_path_factory.mktemp("plugin")
    source = tmp / "ugm-fold-example"  # a copy: pip builds in the source tree
    shutil.copytree(REPO / "plugins" / "ugm-fold-example", source)
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
         "--no-build-isolation", "--target", str(tmp / "site"), str(source)],
        check=True, cwd=tmp,
    )  # fmt: skip
    return tmp / "site"


def with_plugin(plugin_path: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(plugin_path), env.get("PYTHONPATH", "")])
    return env


def test_plugin_is_listed_with_its_package(plugin_path):
    out = subprocess.run(
        [str(Path(sys.executable).parent / "ugm-tasks")],
        env=with_plugin(plugin_path), capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    line = next(line for line in out.splitlines() if line.startswith("fold.diagonal"))
    assert "ugm-fold-example (0.1.0)" in line


def test_plugin_strategy_evaluates_and_resumes_after_a_kill(plugin_path, root):
    """``ugm-evaluate`` with the plugin's strategy through the plugin's own task config
    (``task=diagonal``, found through the entry-point group ``ugm.conf``), killed once the first
    episode is recorded, then run again: it records only the missing episode and completes."""
    run_dir = root / "runs" / "plugin-resume"
    command = [
        str(Path(sys.executable).parent / "ugm-evaluate"),
        *compose_overrides(root),
        "task=diagonal", "policy=random", "init=FLAT", "episodes=2",
        "worlds=1", "gifs=0", "sim.settle_frames=10", f"hydra.run.dir={run_dir}",
    ]  # fmt: skip
    env = with_plugin(plugin_path)
    episodes = run_dir / "episodes.jsonl"
    first = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 600
    while not (episodes.is_file() and episodes.read_text().count("\n") >= 1):
        assert first.poll() is None, first.stdout.read().decode()
        assert time.monotonic() < deadline, "the first episode took too long"
        time.sleep(0.2)
    first.send_signal(signal.SIGKILL)
    first.wait()
    assert episodes.read_text().count("\n") == 1, "killed after the first episode"
    assert not (run_dir / "summary.json").exists()
    second = subprocess.run(command, env=env, capture_output=True, text=True)
    assert second.returncode == 0, second.stdout + second.stderr
    assert "resuming" in second.stdout + second.stderr
    records = [json.loads(line) for line in episodes.read_text().splitlines()]
    assert [r["episode"] for r in records] == [0, 1]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["task"] == "fold.diagonal" and summary["episodes"] == 2
    assert summary["failed_episodes"] == 0, [r["reason"] for r in records]
    assert "fold.diagonal" in (run_dir / "evaluation.json").read_text()
    assert json.loads((run_dir / "evaluation.json").read_text())["task_params"]["params"] == {
        "keypoint_bar": 0.08,
        "iou_bar": 0.7,
    }


def compose_overrides(root: Path) -> list[str]:
    return with_cpu(f"paths.root_dir={root}")

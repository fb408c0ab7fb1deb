"""The task plugin interface: discovery, lazy loading, duplicates, settings, demonstrations,
the footprint IoU and the simulator hooks tasks use (all quick; the episodes that simulate
are in test_tasks_eval.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ugm.tasks.cli  # noqa: F401  (registers the run-directory resolver)
from ugm import conf
from ugm.garments import make_garment
from ugm.sim import GarmentSim, metrics
from ugm.tasks import (
    DemoSet,
    DuplicateTaskError,
    installed_tasks,
    load_task,
    task_id,
    wilson_interval,
)
from ugm.tasks.cli import record, tasks_main
from ugm.tasks.harness import evaluate, read_episodes

BUILT_IN = {
    "unfold",
    "hang",
    "fold.sleeves-bottom",
    "fold.left-right",
    "fold.thirds",
    "fold.one-arm",
    "fold.dress-bottom-up",
    "fold.trousers-left-right",
}

# settings for CPU tests: coarse garments (about 200 particles), a small camera image
CPU = [
    "sim=cpu",
    "sim.camera.resolution=96",
    "category.resolution=0.07",
    "data.garments.train=2",
    "data.garments.val=0",
    "data.garments.test=2",
    "observe_points=1000",
    "initial.rand_moves=1",
]


def with_cpu(*overrides: str) -> list[str]:
    """:data:`CPU` with ``overrides`` (``key=value``) added or replacing its entries."""
    keys = {o.split("=", 1)[0] for o in overrides}
    return [o for o in CPU if o.split("=", 1)[0] not in keys] + list(overrides)


def compose_cfg(name: str, *overrides: str):
    return conf.compose(name, with_cpu(*overrides))


def fake_distribution(root: Path, name: str, entry_points: str) -> None:
    """A minimal installed distribution (``<name>-1.0.dist-info``) under ``root``."""
    info = root / f"{name.replace('-', '_')}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[ugm.tasks]\n{entry_points}\n")


def test_built_in_tasks_register_through_entry_points():
    entries = installed_tasks()
    assert BUILT_IN <= set(entries)
    for name in BUILT_IN:
        assert entries[name].package == "ugm" and entries[name].value.startswith("ugm_tasks.")
    tops_folds = [
        n for n in BUILT_IN if n.startswith("fold.") and "tops" in load_task(n).categories
    ]
    assert len(tops_folds) >= 4
    arms = {load_task(n).arms for n in tops_folds}
    assert arms == {1, 2}
    for category in ("dress", "trousers"):
        assert any(category in load_task(n).categories for n in BUILT_IN if n.startswith("fold."))


def test_only_the_selected_task_is_imported():
    code = (
        "import sys\n"
        "from ugm.tasks import installed_tasks, load_task\n"
        "installed_tasks()\n"
        "print(sorted(m for m in sys.modules if m.startswith('ugm_tasks')))\n"
        "load_task('hang')\n"
        "print(sorted(m for m in sys.modules if m.startswith('ugm_tasks')))\n"
        "print('warp' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert out == ["[]", "['ugm_tasks', 'ugm_tasks.hang']", "False"]


def test_duplicate_task_names_fail_naming_both_packages(tmp_path, monkeypatch, capsys):
    fake_distribution(tmp_path, "ugm-rival", "unfold = ugm_rival:UNFOLD")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(
        DuplicateTaskError, match=r"'unfold'.*'ugm'.*'ugm-rival'|'ugm-rival'.*'ugm'"
    ):
        installed_tasks()
    with pytest.raises(DuplicateTaskError):
        load_task("hang")  # any selection refuses to guess
    assert tasks_main([]) == 2
    assert "ugm-rival" in capsys.readouterr().err


def test_listing_and_describing(capsys):
    assert tasks_main([]) == 0
    out = capsys.readouterr().out
    assert "fold.thirds" in out and "ugm (0.1.0)" in out
    assert tasks_main(["unfold", "fold.one-arm"]) == 0
    out = capsys.readouterr().out
    assert "left_sleeve_end" in out and "normalised coverage > 0.85" in out
    assert "place0 = 0.35 of the way from left_armpit to right_armpit" in out
    assert tasks_main(["fold.nope"]) == 2
    assert "installed are" in capsys.readouterr().err


def test_bad_names_and_settings_are_clear_errors():
    with pytest.raises(ValueError, match=r"unknown task 'fold\.nope': installed are"):
        load_task("fold.nope")
    with pytest.raises(ValueError, match=r"no setting\(s\) \['flings'\].*max_flings"):
        load_task("unfold", flings=2)
    with pytest.raises(ValueError, match=r"no setting\(s\) \['steps'\]"):
        load_task("fold.thirds", steps=())
    with pytest.raises(ValueError, match=r"strategy=NAME: installed are \[.*'thirds'"):
        task_id("fold", None)
    with pytest.raises(ValueError, match="only for task=fold"):
        task_id("hang", "thirds")
    assert task_id("fold", "thirds") == "fold.thirds"
    assert load_task("unfold", max_flings=2).max_flings == 2
    with pytest.raises(ValueError, match=r"not defined for category 'trousers'"):
        load_task("fold.thirds").stages("trousers")


def test_wilson_interval():
    low, high = wilson_interval(5, 10)
    assert low == pytest.approx(0.2366, abs=1e-4) and high == pytest.approx(0.7634, abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_footprint_iou_ignores_pose_but_not_shape():
    g = make_garment("tops", seed=1, resolution="tiny")
    q = g.vertices.astype(np.float64)
    c, s = np.cos(0.7), np.sin(0.7)
    moved = q @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) + [0.3, -0.2, 0.0]
    assert metrics.footprint_iou(q, q, g.faces) == pytest.approx(1.0)
    assert metrics.footprint_iou(moved, q, g.faces) > 0.9
    folded = q.copy()
    left = folded[:, 0] > 0
    folded[left, 0] *= -1  # the left half over the right
    assert metrics.footprint_iou(folded, q, g.faces) < 0.6
    with pytest.raises(ValueError, match="one shape"):
        metrics.footprint_iou(q[:10], q, g.faces)


def test_unfold_flings_the_best_scored_pair_and_breaks_ties_by_preference():
    from types import SimpleNamespace

    from ugm.tasks import flat_xy
    from ugm_tasks.unfold import PAIRS

    g = make_garment("tops", seed=3, resolution="tiny", sleeve_length=0.5)
    episodes = SimpleNamespace(garments=[g, g], world_count=2, category="tops")
    width = [np.linalg.norm(flat_xy(a, g) - flat_xy(b, g)) for _, a, b in PAIRS["tops"]]
    tied = np.zeros((2, 8))  # the oracle's: every point found within an edge
    # the default: the bottom corners, then the sleeve middles (then the trousers' waist corners)
    default = load_task("unfold")
    assert default.prefer == ("bottom_corners", "sleeve_middles", "waist_corners")
    assert default.choose_pairs(episodes, tied).tolist() == [2, 2]
    tied[1, 2:4] = -0.01  # world 1: the sleeve ends not quite found
    unfold = default.configure(prefer=[])  # no preference: the widest tied pair
    best = unfold.choose_pairs(episodes, tied)
    assert best[0] == int(np.argmax(width)) and PAIRS["tops"][best[0]][0] == "sleeve_ends"
    assert best[1] == int(np.argmax(np.where(np.arange(4) == 1, -1.0, width)))
    scored = np.array([[0.9, 0.9, 0.1, 0.1, 0.2, 0.2, 0.3, 0.3]] * 2)  # a learned policy's
    assert unfold.choose_pairs(episodes, scored).tolist() == [0, 0]
    # a preference decides ties only, in its order; a single name is one preference
    corners = unfold.configure(prefer="bottom_corners")
    assert corners.prefer == ("bottom_corners",)
    assert corners.choose_pairs(episodes, tied).tolist() == [2, 2]
    assert corners.choose_pairs(episodes, scored).tolist() == [0, 0]
    tied[1, 4] = -0.01  # world 1: the bottom corners not quite found either
    both = unfold.configure(prefer=["bottom_corners", "sleeve_middles"])
    assert both.choose_pairs(episodes, tied).tolist() == [2, 3]
    # another category's pair is skipped (trousers have no bottom corners); no pair's is refused
    trousers = make_garment("trousers", seed=3, resolution="tiny")
    legs = SimpleNamespace(garments=[trousers], world_count=1, category="trousers")
    legs_width = [
        np.linalg.norm(flat_xy(a, trousers) - flat_xy(b, trousers)) for _, a, b in PAIRS["trousers"]
    ]
    assert int(np.argmax(legs_width)) != 0  # the widest are hems, not the waist corners
    assert default.choose_pairs(legs, np.zeros((1, 8))).tolist() == [0]  # the waist corners
    widest = unfold.configure(prefer=["bottom_corners"])
    assert widest.choose_pairs(legs, np.zeros((1, 8))).tolist() == [int(np.argmax(legs_width))]
    with pytest.raises(ValueError, match=r"\['hems'\] are not grasp pairs of any category"):
        unfold.configure(prefer=["hems"]).choose_pairs(episodes, tied)


def test_rest_time_is_checked():
    hang = load_task("hang")
    assert hang.rest_time > 2.5  # tops slide off the rod for 2-2.5 s (docs/benchmarks.md)
    assert hang.configure(rest_time=0.0).rest_time == 0.0
    assert "judged once at rest, at most 4.0 s" in hang.success_rule()
    for name in ("hang", "unfold", "fold.left-right"):
        task = load_task(name)
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(ValueError, match=f"task '{name}' rest_time must be a finite"):
                task.configure(rest_time=bad)


def test_episode_file_drops_a_torn_last_line(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text('{"episode": 0, "success": true}\n{"episode": 1, "succ')
    assert list(read_episodes(path)) == [0]
    assert path.read_text() == '{"episode": 0, "success": true}\n'


def test_sim_worlds_act_alone_and_restore_states():
    g = make_garment("tops", seed=1, resolution=0.09)
    from test_sim import cpu_config

    sim = GarmentSim([g, g], config=cpu_config())
    q = sim.positions()
    kp = g.keypoints["left_sleeve_end"]
    pick = np.stack([q[w][[kp]] for w in range(2)])
    results = sim.pick_place(
        pick, pick + [0.0, 0.0, 0.1], settle=False, active=np.array([True, False])
    )
    assert results[0].valid and not results[1].valid and "not active" in results[1].reason
    after = sim.positions()
    assert np.linalg.norm(after[0][kp] - q[0][kp]) > 0.02
    assert np.allclose(after[1][:, :2], q[1][:, :2], atol=0.005)  # the idle world stayed put
    sim.set_positions([None, after[0]])
    assert np.allclose(sim.positions()[1], after[0], atol=1e-5)
    assert np.abs(np.concatenate(sim.velocities())).max() < 1e3  # world 1 at rest
    assert np.allclose(sim.velocities()[1], 0.0)
    with pytest.raises(ValueError, match="one per world"):
        sim.drop(seed=[1, 2, 3], settle=False)
    with pytest.raises(ValueError, match=r"positions\[0\]"):
        sim.set_positions([np.zeros((3, 3)), None])
    with pytest.raises(ValueError, match="active"):
        sim.pick_place(pick, pick, active=[1, 0])


def test_flat_episodes_lay_the_garment_down_each_at_its_own_pose():
    """FLAT: the rest state turned about the vertical and shifted, drawn from the episode's
    seed, so that episodes of one garment are not one state repeated; with both 0 it is the
    rest state itself."""
    from ugm.tasks import Episodes, InitialOptions, make_initial_states

    g = make_garment("tops", seed=1, resolution=0.09)
    from test_sim import cpu_config

    sim = GarmentSim([g, g, g], config=cpu_config())
    rest = sim.positions()[0]
    episodes = Episodes(sim, category="tops", seeds=[11, 12, 11], observe_points=500)
    make_initial_states(episodes, "FLAT", options=InitialOptions(flat_yaw_deg=10, flat_shift=0.05))
    q = sim.positions()
    assert not np.allclose(q[0], q[1], atol=1e-3)  # two seeds, two poses
    assert np.allclose(q[0], q[2], atol=1e-5)  # one seed, one pose
    for p in q:  # a turn and a shift in the table plane, no more
        assert np.allclose(p[:, 2], rest[:, 2], atol=1e-5)
        edges = g.faces[:, :2]
        assert np.allclose(
            np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1),
            np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1),
            atol=1e-5,
        )
        moved = np.linalg.norm(p[:, :2].mean(axis=0) - rest[:, :2].mean(axis=0))
        assert moved <= 0.05 + 1e-6
        a = p[:, :2] - p[:, :2].mean(axis=0)
        b = rest[:, :2] - rest[:, :2].mean(axis=0)
        yaw = np.degrees(np.arctan2(np.cross(b, a).sum(), (a * b).sum()))
        assert abs(yaw) <= 10.0 + 1e-3
    make_initial_states(episodes, "FLAT", options=InitialOptions(flat_yaw_deg=0, flat_shift=0))
    assert all(np.allclose(p, rest, atol=1e-5) for p in sim.positions())
    with pytest.raises(ValueError, match="flat_yaw_deg"):
        InitialOptions(flat_yaw_deg=-1)
    with pytest.raises(ValueError, match="flat_shift"):
        InitialOptions(flat_shift=2.0)


def test_demo_is_recorded_from_ground_truth_and_round_trips(tmp_path):
    cfg = compose_cfg("demo", "task=fold", "strategy=left-right", f"paths.root_dir={tmp_path}")
    path = record(cfg)
    assert path.name == "tops-0.07-gap0.008-1shot.npz" and path.with_suffix(".png").is_file()
    demos = DemoSet.load(path)
    task = load_task("fold.left-right")
    demos.check_for(task, "tops")
    (demo,) = demos.demos
    (stage,) = demo.stages
    assert demo.init == "FLAT" and stage.point_names == ("pick0", "pick1", "place0", "place1")
    assert stage.points.shape == (1000, 3) and stage.indices.shape == (4,)
    from ugm.data import make_garment_set

    garment = make_garment_set(
        "tops",
        {"train": 2, "val": 0, "test": 2},
        root=tmp_path / "data" / "garments",
        resolution=0.07,
        progress=False,
    ).load("train")[0]
    assert demo.garment_seed == garment.seed
    names = ["left_shoulder", "left_hem_corner", "right_shoulder", "right_hem_corner"]
    for i, name in zip(stage.indices, names, strict=True):
        seen = garment.vertices[stage.vertex_ids[i], :2]
        assert np.linalg.norm(seen - garment.vertices[garment.keypoints[name], :2]) < 0.08
    assert np.all(stage.errors < 0.08)
    again = DemoSet.load(demos.save(tmp_path / "copy.npz"))
    assert np.array_equal(again.demos[0].stages[0].points, stage.points)
    with pytest.raises(ValueError, match=r"not 'fold\.thirds'"):
        again.check_for(load_task("fold.thirds"), "tops")
    with pytest.raises(ValueError, match="shots must be in"):
        record(compose_cfg("demo", "task=fold", "strategy=left-right", "shots=6"))


def test_settings_file_guards_against_mixing_results(tmp_path):
    from ugm.tasks.harness import SETTINGS_FILE, _check_settings

    _check_settings(tmp_path / SETTINGS_FILE, {"policy": "oracle", "seed": 0})
    _check_settings(tmp_path / SETTINGS_FILE, {"policy": "oracle", "seed": 0})
    with pytest.raises(ValueError, match=r"other settings \(changed: \['seed'\]\)"):
        _check_settings(tmp_path / SETTINGS_FILE, {"policy": "oracle", "seed": 1})
    assert json.loads((tmp_path / SETTINGS_FILE).read_text())["seed"] == 0


def test_evaluation_on_the_val_split_has_its_own_run_directory(tmp_path):
    """Settings are chosen on the val split; its results must never resume the test split's."""
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    with initialize_config_module(config_module="ugm.conf", version_base="1.3"):
        dirs = [
            Path(
                OmegaConf.select(compose("evaluate", o, return_hydra_config=True), "hydra.run.dir")
            )
            for o in ([], ["split=val"])
        ]
    assert dirs[1].name == dirs[0].name + "-val" and dirs[0].parent == dirs[1].parent
    # so for policy=ours matched with the test-time mirror ensemble (mirror_ensemble=true)
    with initialize_config_module(config_module="ugm.conf", version_base="1.3"):
        plain, mirror = (
            Path(
                OmegaConf.select(compose("evaluate", o, return_hydra_config=True), "hydra.run.dir")
            )
            for o in (["policy=ours"], ["policy=ours", "mirror_ensemble=true"])
        )
    assert mirror.name == plain.name.replace("ours-", "ours+mirror-", 1) != plain.name
    # and for each variant's label (ugm-report's ablation rows): `ablation` names ugm-train's
    # config group, so the label is ablation_label; "w/o FA" makes one directory name
    with initialize_config_module(config_module="ugm.conf", version_base="1.3"):
        cfg = compose(
            "evaluate", ["policy=ours", "ablation_label=w/o FA"], return_hydra_config=True
        )
    labelled = Path(OmegaConf.select(cfg, "hydra.run.dir"))
    assert cfg.ablation_label == "w/o FA" and labelled.parent == plain.parent
    assert labelled.name == plain.name.replace("-full-", "-wo_FA-", 1) != plain.name
    # and for ours's default demo file of more than one demo (shots=5); demo=PATH names its own
    with initialize_config_module(config_module="ugm.conf", version_base="1.3"):
        five, given, oracle = (
            Path(
                OmegaConf.select(compose("evaluate", o, return_hydra_config=True), "hydra.run.dir")
            )
            for o in (
                ["policy=ours", "shots=5"],
                ["policy=ours", "shots=5", "demo=five.npz"],
                ["policy=oracle", "shots=5"],
            )
        )
    assert five.name == plain.name.replace("ours-", "ours+5shot-", 1)
    assert given.name == plain.name and oracle.name == dirs[0].name
    with pytest.raises(
        ValueError, match=r"split must be one of \['train', 'val', 'test'\], got 'dev'"
    ):
        evaluate(compose_cfg("evaluate", "split=dev", f"paths.root_dir={tmp_path}"), tmp_path)


def test_ablation_label_comes_from_the_checkpoint_and_must_agree_with_it(tmp_path):
    """ugm-report's ablation rows: a checkpoint trained w/o CD is never filed as 'full'."""
    import torch
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    from ugm.tasks import ablation_label

    def ckpt(name, **hparams):
        path = tmp_path / f"{name}.ckpt"
        torch.save({"hyper_parameters": hparams, "state_dict": {}}, path)
        return str(path)

    full, wo_cd = ckpt("full", ablation="full"), ckpt("wo_cd", ablation="w/o CD")
    adapted = ckpt("adapted", ablation="full", adapted={"task": "fold.left-right"})
    assert ablation_label(policy="ours", ckpt=wo_cd, label=None) == "w/o CD"
    assert ablation_label(policy="ours", ckpt=full, label=None) == "full"
    assert ablation_label(policy="ours", ckpt=full, label="w/o FA") == "w/o FA"
    assert ablation_label(policy="ours", ckpt=adapted, label=None) == "full"
    assert ablation_label(policy="oracle", ckpt=None, label=None) == "full"
    with pytest.raises(ValueError, match=r"'full' does not fit checkpoint .*wo_cd\.ckpt.*'w/o CD'"):
        ablation_label(policy="ours", ckpt=wo_cd, label="full")
    with pytest.raises(ValueError, match=r"'w/o FA' does not fit .*adapted by ugm-adapt"):
        ablation_label(policy="ours", ckpt=adapted, label="w/o FA")
    with pytest.raises(
        ValueError, match=r"'w/o CD' does not fit .*may be labelled 'full' or 'w/o FA'"
    ):
        ablation_label(policy="ours", ckpt=full, label="w/o CD")
    with pytest.raises(ValueError, match=r"ablation_label='w/o CD' with policy='oracle'"):
        ablation_label(policy="oracle", ckpt=None, label="w/o CD")
    with pytest.raises(FileNotFoundError, match=r"missing\.ckpt"):
        ablation_label(policy="ours", ckpt=str(tmp_path / "missing.ckpt"), label=None)
    # the run directory carries it unasked
    with initialize_config_module(config_module="ugm.conf", version_base="1.3"):
        name = Path(
            OmegaConf.select(
                compose("evaluate", ["policy=ours", f"ckpt={wo_cd}"], return_hydra_config=True),
                "hydra.run.dir",
            )
        ).name
    assert "-wo_CD-seed" in name

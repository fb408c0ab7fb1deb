"""``ugm-act`` on what a depth camera would give: a simulated observation with depth noise (the
garment points ``ugm-evaluate``'s ``ours`` policy chose from, and the table around them)
exported in a moved, rotated camera frame, in millimetres. The actions must come back in that
frame and pick what ``ugm-evaluate`` picks on the same state; bad clouds get errors that say
what is wrong."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from test_tasks import compose_cfg, with_cpu
from ugm.act import (
    Actor,
    CloudError,
    GarmentOptions,
    PlaneOptions,
    find_table,
    read_cloud,
    segment_garment,
)
from ugm.act.cli import actor_from_config

OBSERVE = 2000
DEPTH_NOISE = 0.0005  # m, the simulated camera's depth noise (std, along each ray)
SETTINGS = (
    "task=fold",
    "strategy=left-right",
    f"observe_points={OBSERVE}",
    "sim.camera.resolution=256",  # 8 mm pixels on the table: a camera's density, not 2 cm
    f"sim.camera.depth_noise_std={DEPTH_NOISE}",
    "sim.settle_frames=10",
)


def rotation(axis: str, degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


LOOKING_DOWN = np.diag([1.0, -1.0, -1.0])  # an optical frame (x right, y down, z ahead) from above


@pytest.fixture(scope="module")
def scene(smoke_run, tmp_path_factory):
    """What ugm-evaluate's ``ours`` policy sees and chooses at the first stage of episode 0
    (the harness's own set-up: held-out garment 0, its seeded initial state, the policy from
    ``configured.demo_set``), and the table the camera sees around the garment."""
    from ugm.sim import GarmentSim, TopDownCamera
    from ugm.tasks import Episodes, configured, make_initial_states, make_policy

    root = tmp_path_factory.mktemp("act")
    ckpt = smoke_run[3]["ckpt"]
    cfg = compose_cfg(
        "evaluate", f"paths.root_dir={root}", "init=FLAT", "policy=ours", f"ckpt={ckpt}", *SETTINGS
    )
    task, name = configured.configured_task(cfg)
    policy = make_policy("ours", ckpt=ckpt, demos=configured.demo_set(cfg, task, name))
    sim_config = configured.task_sim_config(cfg, task)
    sim = GarmentSim(configured.garments(cfg, "test")[:1], config=sim_config)
    episodes = Episodes(
        sim,
        category="tops",
        seeds=[configured.episode_seed(cfg.seed, 0)],
        observe_points=cfg.observe_points,
        cache_dir=root / "data" / "tasks",
    )
    make_initial_states(episodes, "FLAT", options=configured.initial_options(cfg))
    seen = []
    episodes.observers.append(lambda k, stage, w, obs, idx, sc: seen.append((obs, idx, sc)))
    stage = task.stages("tops")[0]
    chosen, _ = episodes.choose(0, stage, policy)
    ((obs, indices, scores),) = seen
    assert not episodes.failures[0]
    camera = TopDownCamera(sim_config.camera)
    res = sim_config.camera.resolution
    rows, cols = np.nonzero(~obs.mask)
    rays = camera.pixel_to_ray(np.stack([cols + 0.5, rows + 0.5], axis=1))
    rays /= -rays[:, 2:3]  # a step of 1 m in depth
    depth = camera.centre[2] + np.random.default_rng(0).normal(0.0, DEPTH_NOISE, len(rays))
    table = camera.centre + rays * depth[:, None]  # the table z = 0, seen with the same noise
    assert len(table) > 0.5 * res * res
    # The segmentation's floor between the two: the simulated cloth rests at about its particle
    # radius above the table (2.6-4 mm with the depth noise), close to ugm-act's default floor
    # of 3 mm, which is set for real cloth (1-2 mm thick) and real cameras' noise.
    highest_table, lowest_cloth = table[:, 2].max(), obs.points[:, 2].min()
    assert highest_table < lowest_cloth, "the table's noise reaches the cloth: no floor between"
    return {
        "floor": 0.5 * (highest_table + lowest_cloth),  # m above the table
        "root": root,
        "ckpt": ckpt,
        "points": obs.points.astype(np.float64),  # (N, 3) world, m
        "table": table,
        "indices": indices,
        "chosen": chosen[0],  # (P, 3) world, m
        "scores": scores,
        "point_names": stage.point_names,
        "demo": configured.demo_path(cfg, name),
    }


def test_ours_policy_with_the_mirror_ensemble(scene):
    """``mirror_ensemble=True`` gives ``ours`` the features of the cloud beside those of its
    mirror (twice the length, unit length) and its own choice; only ``ours`` takes it."""
    from ugm.tasks import DemoSet, make_policy

    demos = DemoSet.load(scene["demo"])
    plain = make_policy("ours", ckpt=scene["ckpt"], demos=demos)
    mirror = make_policy("ours", ckpt=scene["ckpt"], demos=demos, mirror_ensemble=True)
    points = scene["points"].astype(np.float32)  # (N, 3) m
    plain_features, features = plain.cloud_features(points), mirror.cloud_features(points)
    assert features.shape == (len(points), 2 * plain_features.shape[1])
    np.testing.assert_allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-5)
    query = mirror.query(0, stage := mirror.demos.demos[0].stages[0])
    assert query.shape == (len(stage.point_names), features.shape[1])
    indices, scores = mirror.choose(0, stage, points)
    assert indices.shape == (len(stage.point_names),) and np.all(np.abs(scores) <= 1 + 1e-5)
    with pytest.raises(ValueError, match=r"mirror_ensemble=true is a setting of policy=ours"):
        make_policy("oracle", mirror_ensemble=True)


def camera_cloud(scene, rotation_wc: np.ndarray, centre: np.ndarray, *, noise_mm: float = 0.0):
    """The scene's points in a camera frame (rotation camera -> world, camera centre in m), in
    mm, with ``noise_mm`` more noise: garment rows first (in the policy's order), then the
    table."""
    world = np.concatenate([scene["points"], scene["table"]])
    camera = (world - centre) @ rotation_wc  # rows: R^T (p - c)
    return 1000.0 * camera + np.random.default_rng(1).normal(0.0, noise_mm, size=camera.shape)


def to_world_mm(points_mm: np.ndarray, rotation_wc: np.ndarray, centre: np.ndarray):
    return (points_mm / 1000.0) @ rotation_wc.T + centre


def write_ply(path: Path, points: np.ndarray) -> Path:
    """A binary PLY of float32 points, as cameras write them (trimesh's export)."""
    import trimesh

    trimesh.PointCloud(points).export(path)
    return path


def write_ply_double(path: Path, points: np.ndarray) -> Path:
    """A binary PLY of float64 points: read back and mapped into the table frame, they are the
    float32 points the policy saw, bit for bit (float32 millimetres would move them by up to
    0.1 um, enough to swap near-ties of the smoke network, whose features are all alike)."""
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
        "property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    path.write_bytes(header.encode() + np.asarray(points, dtype="<f8").tobytes())
    return path


def test_ugm_act_command_matches_ugm_evaluate_with_extrinsics(scene, tmp_path):
    """``ugm-act`` as a user types it: a .ply in millimetres in a camera frame moved and turned
    every way, the camera's extrinsics as JSON."""
    r_wc = rotation("z", 35.0) @ rotation("y", 12.0) @ LOOKING_DOWN @ rotation("x", -8.0)
    centre = np.array([0.15, -0.25, 1.6])
    cloud = write_ply_double(tmp_path / "scan.ply", camera_cloud(scene, r_wc, centre))
    extrinsics = tmp_path / "extrinsics.json"
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = r_wc, centre
    extrinsics.write_text(json.dumps({"camera_to_world": matrix.tolist(), "table_height": 0.0}))
    out = tmp_path / "run"
    command = [
        sys.executable, "-m", "ugm.act.cli", f"cloud={cloud}", f"camera={extrinsics}",
        f"ckpt={scene['ckpt']}", f"demo={scene['demo']}", f"hydra.run.dir={out}",
        "policy_device=cpu", f"garment.min_height={scene['floor']:.6f}",
        *with_cpu(f"paths.root_dir={scene['root']}", *SETTINGS),
    ]  # fmt: skip
    proc = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    actions = json.loads((out / "actions.json").read_text())
    assert actions["units"] == "mm" and actions["frame"]["source"] == "extrinsics"
    assert actions["task"] == "fold.left-right" and actions["garment"]["sampled"] == OBSERVE
    # the garment found is exactly what the simulated camera saw of it, so the network gets
    # the policy's very input, in the table frame (the world's, from the extrinsics)
    assert actions["garment"]["points"] == len(scene["points"])
    (stage,) = actions["stages"]
    points = stage["points"]
    assert list(points) == list(scene["point_names"])
    rows = [points[n]["row"] for n in scene["point_names"]]
    given = read_cloud(cloud)
    for n in scene["point_names"]:  # the chosen points are points of the input cloud
        assert points[n]["input"] == given[points[n]["row"]].tolist()
    assert rows == scene["indices"].tolist()  # the very points ugm-evaluate chose
    xyz = np.array([points[n]["input"] for n in scene["point_names"]])
    assert np.allclose(to_world_mm(xyz, r_wc, centre), scene["chosen"], atol=1e-5)
    scores = [points[n]["score"] for n in scene["point_names"]]
    assert np.allclose(scores, scene["scores"], atol=1e-5)
    primitive = stage["primitive"]
    assert primitive["name"] == "pick_place" and primitive["params"]["arms"] == 2
    assert primitive["params"]["lift_height"] > 0
    for name in ("pick0", "pick1", "place0", "place1"):
        assert np.allclose(primitive["points"][name]["input"], points[name]["input"], atol=1e-6)
    assert (out / "actions.png").stat().st_size > 20_000
    assert "step1: pick_place" in proc.stdout


@pytest.fixture(scope="module")
def actor(scene):
    return Actor.load(scene["ckpt"], scene["demo"], points=OBSERVE)


def test_python_api_finds_the_table_itself(scene, actor, tmp_path):
    """No extrinsics: the table plane is found in a cloud with 1 mm more noise (a camera tilted
    about its x axis, so that the table frame's axes are the world's) and the garment is
    segmented; the chosen points are garment points of the input, in its frame."""
    r_wc = LOOKING_DOWN @ rotation("x", 15.0)
    centre = np.array([-0.1, 0.3, 1.4])
    cloud = camera_cloud(scene, r_wc, centre, noise_mm=1.0)
    actions = actor.act(cloud.astype(np.float32), units="auto")
    assert actions.units == "mm" and actions.frame.source == "plane fit"
    normal, offset = actions.frame.plane_in_input()
    up = r_wc.T @ np.array([0.0, 0.0, 1.0])  # world z in camera axes
    assert np.degrees(np.arccos(normal @ up)) < 0.5
    assert offset == pytest.approx(1000 * centre[2], abs=3.0)  # camera height, mm
    assert np.allclose(actions.frame.rotation, r_wc, atol=0.01)  # the world's axes
    garment = actions.garment_rows
    assert np.mean(garment < len(scene["points"])) > 0.99  # garment rows come first
    assert len(garment) > 0.97 * len(scene["points"])
    (stage,) = actions.stages
    assert set(stage.rows) <= set(garment) and np.all(stage.scores <= 1.0)
    assert np.array_equal(stage.points, cloud.astype(np.float32)[stage.rows])
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = r_wc, centre
    known = actor.act(cloud.astype(np.float32), camera=matrix)  # the extrinsics, as an array
    assert known.frame.source == "extrinsics"
    assert np.allclose(known.frame.rotation, actions.frame.rotation, atol=0.01)
    json_path, picture = actor.save(actions, tmp_path)
    assert json.loads(json_path.read_text())["frame"]["source"] == "plane fit"
    assert picture.is_file()


def test_cloud_formats_read_the_same_points(tmp_path):
    from pypcd4 import PointCloud

    points = np.random.default_rng(0).normal(size=(50, 3))
    points[7] = np.nan  # an organised cloud's hole
    write_ply(tmp_path / "a.ply", points)
    PointCloud.from_xyz_points(points.astype(np.float32)).save(tmp_path / "a.pcd")
    np.save(tmp_path / "a.npy", points.reshape(5, 10, 3))
    np.savez(tmp_path / "a.npz", points=points, colours=np.zeros_like(points))
    for name in ("a.ply", "a.pcd", "a.npy", "a.npz"):
        got = read_cloud(tmp_path / name)
        assert got.shape == (50, 3) and np.isnan(got[7]).all(), name
        assert np.allclose(got[~np.isnan(got[:, 0])], points[~np.isnan(points[:, 0])], atol=1e-6)
    (tmp_path / "bad.ply").write_text("not a ply")
    with pytest.raises(CloudError, match=r"bad\.ply.*could not be read"):
        read_cloud(tmp_path / "bad.ply")
    with pytest.raises(CloudError, match=r"unknown format '\.xyz'"):
        (tmp_path / "a.xyz").write_text("")
        read_cloud(tmp_path / "a.xyz")
    with pytest.raises(CloudError, match="does not exist"):
        read_cloud(tmp_path / "none.ply")
    np.savez(tmp_path / "two.npz", a=points, b=points)
    with pytest.raises(CloudError, match="name the points array 'points'"):
        read_cloud(tmp_path / "two.npz")
    np.save(tmp_path / "flat.npy", points[:, :2])
    with pytest.raises(CloudError, match=r"must be \(N, 3\)"):
        read_cloud(tmp_path / "flat.npy")


def table_and_cloth(n_table: int, n_cloth: int, *, half=0.25, noise=0.001, seed: int = 0):
    """A camera-frame cloud (m): a 1.6 m table 1.2 m below the camera (z ahead) and a flat
    cloth ``2 * half`` wide, 1 cm above it in the middle; ``noise`` m of noise."""
    rng = np.random.default_rng(seed)
    table = np.c_[rng.uniform(-0.8, 0.8, (n_table, 2)), np.full(n_table, 1.2)]
    table = table[np.abs(table[:, :2]).max(axis=1) > half + 0.01]
    cloth = np.c_[rng.uniform(-half, half, (n_cloth, 2)), np.full(n_cloth, 1.19)]
    return np.concatenate([table, cloth]) + rng.normal(0, noise, (len(table) + n_cloth, 3))


def test_table_is_not_the_top_of_a_flat_cloth():
    """A flat cloth filling more of the view than the table: its top is the largest plane,
    but the table lies just below it, so the table is the plane under it."""
    cloud = table_and_cloth(3000, 8000)
    frame = find_table(cloud, 1.0, PlaneOptions(), "<test>")
    height = frame.to_table(cloud)[:, 2]
    assert np.median(height[-8000:]) == pytest.approx(0.01, abs=0.002)
    assert np.median(np.abs(height[:-8000])) < 0.002


def test_bad_clouds_get_clear_errors(actor):
    with pytest.raises(CloudError, match="empty"):
        actor.act(np.zeros((0, 3)))
    with pytest.raises(CloudError, match="all 10 points are NaN"):
        actor.act(np.full((10, 3), np.nan))
    with pytest.raises(CloudError, match=r"must be \(N, 3\)"):
        actor.act(np.zeros((10, 2)))
    with pytest.raises(CloudError, match="no table plane"):
        actor.act(np.random.default_rng(0).normal(size=(3000, 3)))
    with pytest.raises(CloudError, match=r"no garment: no point between 3 mm and 0\.5 m"):
        actor.act(table_and_cloth(3000, 0, noise=0.0))
    with pytest.raises(CloudError, match=r"no garment: above the table are only \d+ scattered"):
        actor.act(table_and_cloth(3000, 0))
    with pytest.raises(CloudError, match=r"garment too small.* 4\.\d cm across"):
        actor.act(table_and_cloth(4000, 400, half=0.02))
    with pytest.raises(ValueError, match="no stage 'step9'"):
        actor.act(table_and_cloth(4000, 3000), stage="step9")
    with pytest.raises(CloudError, match="not a rotation"):
        actor.act(table_and_cloth(4000, 3000), camera=2.0 * np.eye(4))


def test_cut_off_garment_is_refused(scene):
    world = np.concatenate([scene["points"], scene["table"]])
    middle = np.median(scene["points"][:, 0])
    cropped = world[world[:, 0] < middle]  # the view ends halfway across the garment
    frame = find_table(cropped - [0, 0, 2.0], 1.0, PlaneOptions(), "<test>")
    with pytest.raises(CloudError, match="cut off"):
        segment_garment(frame.to_table(cropped - [0, 0, 2.0]), GarmentOptions(), "<test>")


def test_config_builds_the_actor(scene):
    cfg = compose_cfg(
        "act",
        f"paths.root_dir={scene['root']}",
        "cloud=unused.ply",
        f"ckpt={scene['ckpt']}",
        f"demo={scene['demo']}",
        *SETTINGS,
    )
    actor = actor_from_config(cfg)
    assert actor.points == OBSERVE and actor.task.name == "fold.left-right"
    assert actor.sim_config is not None and actor.garment.min_height == 0.003
    env = {**os.environ, "UGM_ROOT": str(scene["root"])}
    out = subprocess.run(
        [sys.executable, "-m", "ugm.act.cli", "--cfg", "job"],
        capture_output=True, text=True, env=env, check=True,
    ).stdout  # fmt: skip
    assert "cloud: ???" in out and "observe_points: 10000" in out


def test_tasks_describe_their_primitives():
    """What each built-in task would run on chosen points, as ugm-act reports it."""
    from ugm.sim import RackConfig, SimConfig
    from ugm.tasks import load_task

    config = SimConfig(rack=RackConfig())
    points = np.arange(24, dtype=np.float64).reshape(8, 3)
    scores = np.array([0.1, 0.2, 0.3, 0.3, 0.9, 0.8, 0.5, 0.5])
    fling = load_task("unfold").primitive("tops", 0, points, scores, sim_config=config)
    assert fling.name == "fling" and fling.params["pair"] == "bottom_corners"
    assert np.array_equal(fling.points["pick0"], points[4])
    assert np.array_equal(fling.points["pick1"], points[5])
    assert fling.params["pair_scores"]["shoulders"] == pytest.approx(0.15)
    assert fling.params["speed"] == config.gripper.fling_speed
    hang = load_task("hang").primitive("dress", 0, points[:1], scores[:1], sim_config=config)
    assert hang.name == "hang" and np.array_equal(hang.points["pick0"], points[0])
    assert hang.params["rack"]["rod_height"] == RackConfig().rod_height
    fold = load_task("fold.one-arm").primitive("tops", 2, points[:2], scores[:2])
    assert fold.name == "pick_place" and fold.params == {"arms": 1}
    assert np.array_equal(fold.points["place0"], points[1])

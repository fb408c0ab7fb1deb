"""``python -m ugm.act.bench``: how long ``ugm-act`` takes on a full camera frame.

The scene: a top of the default resolution laid flat, seen by the simulator's top-down camera
(``--resolution`` pixels square) with 1 mm depth noise; every pixel becomes a point (cloth or
table), written in a tilted camera's frame in millimetres as .ply and .pcd (float32). Timed:
reading each file, finding the table plane, segmenting the garment, and ``Actor.act`` end to
end (the network on ``--points`` sampled points; an untrained network of the default
``conf/model`` size, which is as fast as a trained one) and ``Actor.save`` (JSON and picture).

    python -m ugm.act.bench                       # CPU, about a minute on 2 cores
    python -m ugm.act.bench --device cuda --json outputs/bench-act.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def scene(resolution: int, noise: float, seed: int = 0):
    """(P, 3) float64 world points of every pixel (the flat top, then the table), the garment,
    and the flat top's observation (for the demonstration)."""
    from ugm.garments import make_garment
    from ugm.sim import CameraConfig, TopDownCamera

    garment = make_garment("tops", seed=seed)
    config = CameraConfig(resolution=resolution, depth_noise_std=noise)
    camera = TopDownCamera(config)
    (obs,) = camera.observe([garment.vertices], [garment.faces], 10_000, seed=seed)
    rows, cols = np.indices((resolution, resolution)).reshape(2, -1)
    rays = camera.pixel_to_ray(np.stack([cols + 0.5, rows + 0.5], axis=1))
    rays /= -rays[:, 2:3]
    depth = obs.depth.reshape(-1).astype(np.float64)
    table = ~np.isfinite(depth)
    rng = np.random.default_rng(seed)
    depth[table] = config.height + rng.normal(0.0, noise, int(table.sum()))
    points = camera.centre + rays * depth[:, None]
    return np.concatenate([points[~table], points[table]]), garment, obs


def demo_set(garment, obs, task):
    """A one-shot demonstration on the flat top: each stage's points are the observed points
    nearest to their ground-truth places (what the oracle records)."""
    from ugm.tasks import Demo, DemoSet, DemoStage, flat_xy

    stages = []
    for stage in task.stages("tops"):
        flat = garment.vertices[obs.vertex_ids, :2]
        places = np.stack([flat_xy(ref, garment) for ref in stage.points.values()])
        d = np.linalg.norm(flat[None] - places[:, None], axis=-1)
        indices = d.argmin(axis=1)
        stages.append(
            DemoStage(
                stage.name, stage.point_names, obs.points, obs.vertex_ids, indices,
                d[np.arange(len(indices)), indices].astype(np.float32),
            )
        )  # fmt: skip
    return DemoSet(task.name, "tops", "default", [Demo(int(garment.seed), "FLAT", stages)])


def untrained_checkpoint(path: Path) -> Path:
    import torch
    from omegaconf import OmegaConf

    from ugm.conf import CONF_DIR
    from ugm.models import PointNet2

    model_cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "model" / "pointnet2.yaml"))
    weights = {f"model.{k}": v for k, v in PointNet2(**model_cfg).state_dict().items()}
    torch.save({"hyper_parameters": {"model": model_cfg, "category": "tops"}, "state_dict": weights}, path)  # fmt: skip
    return path


def timed(results: dict, name: str, fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    results[name] = round(best, 4)
    print(f"{name:<28} {best * 1000:9.1f} ms")
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m ugm.act.bench", description=__doc__)
    parser.add_argument("--resolution", type=int, default=720, help="camera pixels square")
    parser.add_argument("--points", type=int, default=10_000, help="points the network sees")
    parser.add_argument("--device", default="cpu", help="torch device of the network")
    parser.add_argument("--repeat", type=int, default=3, help="runs per timing (the best)")
    parser.add_argument("--json", type=Path, help="also write the timings here")
    args = parser.parse_args(argv)

    import trimesh
    from pypcd4 import PointCloud

    from ugm.act import Actor, GarmentOptions, PlaneOptions, find_table, read_cloud, segment_garment
    from ugm.tasks import load_task, make_policy

    world, garment, obs = scene(args.resolution, 0.001)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, -0.966, -0.259], [0.0, 0.259, -0.966]])  # 15 deg
    centre = np.array([0.0, -0.4, 1.5])
    camera_mm = (1000.0 * (world - centre) @ tilt).astype(np.float32)
    task = load_task("fold.thirds")
    results = {"cloud_points": len(camera_mm), "garment_pixels": int(np.isfinite(obs.depth).sum())}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        trimesh.PointCloud(camera_mm).export(tmp / "scan.ply")
        PointCloud.from_xyz_points(camera_mm).save(tmp / "scan.pcd")
        cloud = timed(results, "read .ply", lambda: read_cloud(tmp / "scan.ply"), args.repeat)
        timed(results, "read .pcd", lambda: read_cloud(tmp / "scan.pcd"), args.repeat)
        frame = timed(
            results, "find table plane",
            lambda: find_table(cloud, 0.001, PlaneOptions(), "scan"), args.repeat,
        )  # fmt: skip
        table = frame.to_table(cloud)
        found = timed(
            results, "segment garment",
            lambda: segment_garment(table, GarmentOptions(), "scan"), args.repeat,
        )  # fmt: skip
        results["garment_points"] = len(found)
        ckpt = untrained_checkpoint(tmp / "untrained.ckpt")
        demos = demo_set(garment, obs, task)
        policy = make_policy("ours", ckpt=ckpt, demos=demos, device=args.device)
        actor = Actor(policy, task, category="tops", points=args.points)
        policy.query(0, task.stages("tops")[0]), policy.query(1, task.stages("tops")[1])

        def act():  # a new sample of the garment each run, so the network runs each time
            actor.seed += 1
            return actor.act(tmp / "scan.ply")

        actions = timed(results, "Actor.act (2 stages)", act, args.repeat)
        timed(results, "Actor.save (json + png)", lambda: actor.save(actions, tmp), 1)
    results.update(resolution=args.resolution, points=args.points, device=args.device)
    if args.json:
        from ugm._atomic import write_json

        write_json(args.json, results)
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()

"""Issue 11's fold probe: does a left-right fold stay folded after the release?

Tops 2 and 4 (tiny, or at the edge length given), the left-right fold (left shoulder and left
hem corner onto the right ones) as one two-arm ``pick_place(settle=False)`` from flat, then one
second of free frames; prints, per top, the distance between each placed corner and its target
(shoulders / hem corners, m) at the release, 10 frames later and a second later, the height the
grippers let go at, the cloth's height then (95th percentile of its particles, m) and the mean
particle speed at the end.

    .venv/bin/python tools/fold_probe.py PROFILE [resolution=EDGE] [KEY=VALUE ...]
PROFILE: a sim config group (default, cpu); resolution: the tops' mesh edge length, m (default
tiny); KEY=VALUE: sim overrides."""

import sys

import numpy as np

from ugm.garments import make_garment
from ugm.sim import GarmentSim
from ugm.sim.bench import sim_config


def gaps(sim, picked: list[int], targets: list[int]) -> str:
    """Distances (m) between the picked keypoints and their targets, "a/b"."""
    p = sim.positions()[0]
    return "/".join(f"{d:.3f}" for d in np.linalg.norm(p[picked] - p[targets], axis=1))


profile, overrides = sys.argv[1], sys.argv[2:]
resolution = "tiny"
for kv in [kv for kv in overrides if kv.startswith("resolution=")]:
    resolution = float(kv.split("=", 1)[1])
    overrides.remove(kv)
cfg = sim_config(profile, overrides, device="cpu")
for seed in (2, 4):
    top = make_garment("tops", seed=seed, resolution=resolution)
    kp = top.keypoints
    picked = [kp["left_shoulder"], kp["left_hem_corner"]]
    targets = [kp["right_shoulder"], kp["right_hem_corner"]]
    sim = GarmentSim([top], config=cfg)
    q = sim.positions()[0]
    sim.pick_place(q[picked][None], q[targets][None], settle=False)

    at_release = gaps(sim, picked, targets)
    let_go = sim.positions()[0][picked, 2].max()
    sim.step(10)
    after_10 = gaps(sim, picked, targets)
    sim.step(int(cfg.fps) - 10)
    speed = np.linalg.norm(sim.velocities()[0], axis=1).mean()
    height = np.percentile(sim.positions()[0][:, 2], 95)
    print(
        f"{profile} {overrides} edge {top.edge_length:.3f} m top {seed}: shoulders/hem corners "
        f"apart {at_release} -> {after_10} (10 frames) -> {gaps(sim, picked, targets)} (1 s); "
        f"let go {let_go:.3f} m up; cloth height then {height:.3f} m; mean speed {speed:.3f} m/s",
        flush=True,
    )

"""Issue 11's fold probe: does a left-right fold stay folded after the release?

Tiny tops 2 and 4, the left-right fold (left shoulder and left hem corner onto the right ones)
as one two-arm ``pick_place(settle=False)`` from flat, then one second of free frames; prints,
per top, the distance between each placed corner and its target (shoulders / hem corners, m) at
the release, 10 frames later and a second later, and the mean particle speed at the end.

    .venv/bin/python tools/fold_probe.py PROFILE [KEY=VALUE ...]
PROFILE: a sim config group (default, cpu); KEY=VALUE: sim overrides."""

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
cfg = sim_config(profile, overrides, device="cpu")
for seed in (2, 4):
    top = make_garment("tops", seed=seed, resolution="tiny")
    kp = top.keypoints
    picked = [kp["left_shoulder"], kp["left_hem_corner"]]
    targets = [kp["right_shoulder"], kp["right_hem_corner"]]
    sim = GarmentSim([top], config=cfg)
    q = sim.positions()[0]
    sim.pick_place(q[picked][None], q[targets][None], settle=False)

    at_release = gaps(sim, picked, targets)
    sim.step(10)
    after_10 = gaps(sim, picked, targets)
    sim.step(int(cfg.fps) - 10)
    speed = np.linalg.norm(sim.velocities()[0], axis=1).mean()
    print(
        f"{profile} {overrides} top {seed}: shoulders/hem corners apart {at_release} -> "
        f"{after_10} (10 frames) -> {gaps(sim, picked, targets)} (1 s); mean speed then {speed:.3f} m/s",
        flush=True,
    )

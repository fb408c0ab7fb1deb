"""Issue 10's rest probe: does a tiny top come to rest after a self-play move?

Tops 3, 4 and 5 (tiny), two random pick-and-place moves each from flat (as
``GarmentSim.random_deform`` draws them, from ``[1, top seed, move]``), each followed by one
second of free frames; prints, per move, the mean particle speed over the second half of that
second, the mean of the largest particle speed, and the first frame at which the largest / the
90th-percentile / the mean particle speed was below 0.05 m/s (``None``: never), then a summary.

    .venv/bin/python tools/rest_probe.py PROFILE [KEY=VALUE ...]
    .venv/bin/python tools/rest_probe.py default cloth.contact_ke=1.0e4
PROFILE: a sim config group (default, cpu); KEY=VALUE: sim overrides."""

import sys

import numpy as np

from ugm.garments import make_garment
from ugm.sim import GarmentSim
from ugm.sim.bench import sim_config

profile, overrides = sys.argv[1], sys.argv[2:]
cfg = sim_config(profile, overrides, device="cpu")
rows = []


def first_below(speeds: list[float]):
    return next((i + 1 for i, s in enumerate(speeds) if s < 0.05), None)


for seed in (3, 4, 5):
    garment = make_garment("tops", seed=seed, resolution="tiny")
    sim = GarmentSim([garment], config=cfg)
    for move in range(2):
        rng = np.random.default_rng([1, seed, move])
        pick, place = sim._random_pick_place(0, sim.positions()[0], rng)
        sim.pick_place(pick[None], place[None], settle=False)
        mean, largest, p90 = [], [], []
        for _ in range(cfg.fps):  # one second
            sim.step(1)
            speed = np.linalg.norm(sim.velocities()[0], axis=1)
            mean.append(speed.mean())
            largest.append(speed.max())
            p90.append(np.percentile(speed, 90))
        half = cfg.fps // 2
        rows.append(
            {
                "seed": seed,
                "move": move,
                "mean_late": round(float(np.mean(mean[half:])), 4),
                "largest_late": round(float(np.mean(largest[half:])), 3),
                "settle_largest": first_below(largest),
                "settle_p90": first_below(p90),
                "settle_mean": first_below(mean),
            }
        )
        print(profile, overrides, rows[-1], flush=True)
late = np.array([r["mean_late"] for r in rows])
settled = sum(r["settle_largest"] is not None for r in rows)
print(
    f"SUMMARY {profile} {overrides}: mean speed 0.5-1 s after the release: mean {late.mean():.3f} "
    f"(range {late.min():.3f}-{late.max():.3f}) m/s; settle rule met within 1 s: "
    f"{settled} of {len(rows)}"
)

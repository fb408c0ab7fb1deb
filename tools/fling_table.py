"""Issue 11's fling table: the val tops (tiny, `sim=cpu`), one simulator of one world per top,
each flung once by a keypoint pair from a flat or a RAND state; prints coverage per top.

    .venv/bin/python tools/fling_table.py START PAIR [KEY=VALUE ...]
    .venv/bin/python tools/fling_table.py rand hem_corner gripper.fling_max_height=1.8
START: flat, or rand (``random_deform(3, seed=0)``, each world its own moves; the same state
for every PAIR under the same physics); PAIR: a keypoint name without left_/right_ (hem_corner,
sleeve_middle, sleeve_end, shoulder), or two full names with a comma
(left_sleeve_end,right_hem_corner); KEY=VALUE: sim overrides. Env: SEEDS (garment seeds,
default the val tops 1000000-1000003), GIF=DIR (a rollout GIF per top)."""

import json
import os
import sys
import time

import numpy as np
from omegaconf import OmegaConf

from ugm import conf
from ugm.garments import make_garment
from ugm.sim import metrics
from ugm.sim.config import SimConfig
from ugm.sim.demo import FrameRecorder, write_animation
from ugm.sim.sim import GarmentSim

start, pair, overrides = sys.argv[1], sys.argv[2], sys.argv[3:]
if start not in ("flat", "rand"):
    sys.exit(f"START must be flat or rand, got {start!r}")
seeds = [int(s) for s in os.environ.get("SEEDS", "1000000 1000001 1000002 1000003").split()]
cfg = conf.compose("train", ["sim=cpu", *(f"sim.{kv}" for kv in overrides)])
config = SimConfig.from_dict(OmegaConf.to_container(cfg.sim, resolve=True))
garments = [make_garment("tops", seed=s, resolution="tiny") for s in seeds]
sim = GarmentSim(garments, config=config)
t0 = time.time()
if start == "rand":
    sim.random_deform(3, seed=0)  # each world its own moves (GarmentSim._world_rng)
q = sim.positions()
before = [metrics.coverage(q[w], g) for w, g in enumerate(garments)]
names = pair.split(",") if "," in pair else [f"left_{pair}", f"right_{pair}"]
pick = np.stack([np.stack([q[w][g.keypoints[n]] for n in names]) for w, g in enumerate(garments)])
recorder = FrameRecorder(sim, range(len(seeds)), every=3) if os.environ.get("GIF") else None
if recorder:
    sim.frame_callbacks.append(recorder)
results = sim.fling(pick)
q = sim.positions()
after = [metrics.coverage(q[w], g) for w, g in enumerate(garments)]
if recorder:
    recorder.keep(sim)
    for w, s in enumerate(seeds):
        write_animation(
            recorder.frames[w], garments[w], f"{os.environ['GIF']}/{start}-{pair}-{s}.gif"
        )
print(
    json.dumps(
        {
            "start": start,
            "pair": pair,
            "overrides": overrides,
            "before": [round(c, 3) for c in before],
            "after": [round(c, 3) for c in after],
            "mean_after": round(float(np.mean(after)), 3),
            "above_0.85": int(sum(c > 0.85 for c in after)),
            "centre_after": [
                np.round(q[w][:, :2].mean(axis=0), 2).tolist() for w in range(len(seeds))
            ],
            "lowest_point": [
                round(r.measured["lowest_point"], 3) if r.measured else None for r in results
            ],
            "reasons": [r.reason for r in results if not r.valid],
            "seconds": round(time.time() - t0),
        }
    ),
    flush=True,
)

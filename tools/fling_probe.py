"""Issue 11's fling probe: one tiny top (sim=cpu), a RAND state (random_deform(3, seed)), one
fling by a keypoint pair; prints coverage before and after and the fling's measurements.

    .venv/bin/python tools/fling_probe.py SEED TRUNCATION FLING_SPEED [PAIR [KEY=VALUE ...]]
    .venv/bin/python tools/fling_probe.py 2 colour 0.3 hem_corner
TRUNCATION: cloth.self_contact_truncation (colour, own_colour, iteration); PAIR: a keypoint
name without left_/right_ (sleeve_end, shoulder, hem_corner, ...); KEY=VALUE: sim overrides
(e.g. cloth.friction=0.1)."""

import json
import sys
import time

import numpy as np
from omegaconf import OmegaConf

from ugm import conf
from ugm.garments import make_garment
from ugm.sim import metrics
from ugm.sim.config import SimConfig
from ugm.sim.sim import GarmentSim

seed, schedule, speed = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
pair = sys.argv[4] if len(sys.argv) > 4 else "sleeve_end"
cfg = conf.compose("train", ["sim=cpu", *(f"sim.{kv}" for kv in sys.argv[5:])])
sim_dict = OmegaConf.to_container(cfg.sim, resolve=True)
sim_dict["cloth"]["self_contact_truncation"] = schedule
sim_dict["gripper"]["fling_speed"] = speed
g = make_garment("tops", seed=seed, resolution="tiny")
sim = GarmentSim([g], config=SimConfig.from_dict(sim_dict))
t0 = time.time()
sim.random_deform(3, seed=seed)
q = sim.positions()[0]
before = metrics.coverage(q, g)
pick = np.stack([q[g.keypoints[f"left_{pair}"]], q[g.keypoints[f"right_{pair}"]]])[None]
r = sim.fling(pick)[0]
q = sim.positions()[0]
after = metrics.coverage(q, g)
print(
    json.dumps(
        {
            "seed": seed,
            "schedule": schedule,
            "fling_speed": speed,
            "pair": pair,
            "overrides": sys.argv[5:],
            "before": round(before, 3),
            "after": round(after, 3),
            "valid": r.valid,
            "reason": r.reason,
            "measured": {k: round(float(v), 3) for k, v in (r.measured or {}).items()},
            "highest_after": round(float(q[:, 2].max()), 3),
            "seconds": round(time.time() - t0),
        }
    ),
    flush=True,
)

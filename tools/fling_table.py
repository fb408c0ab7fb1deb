"""Issue 11's fling table: one simulator of one world per top, each flung once by a keypoint
pair from a flat or a RAND state; prints coverage per top.

    .venv/bin/python tools/fling_table.py START PAIR [KEY=VALUE ...]
    .venv/bin/python tools/fling_table.py rand hem_corner gripper.fling_max_height=1.8
START: flat, rand (``random_deform(3, seed=0)``, each world its own moves; the same state for
every PAIR under the same physics), or both (each top twice: a RAND world, then a flat one);
PAIR: a keypoint name without left_/right_ (hem_corner, sleeve_middle, sleeve_end, shoulder),
or two full names with a comma (left_sleeve_end,right_hem_corner); KEY=VALUE: sim overrides.
Env:
  PROFILE  cpu (default: ``sim=cpu``, tiny val tops 1000000-1000003) or default (the GPU
           profile, default-resolution test tops 2000000-2000003)
  SEEDS    garment seeds, instead of the profile's
  STATES   an .npz of the RAND states: loaded if it exists (so that runs under different
           physics fling from the same states), else made under these overrides and written
  GIF=DIR  a rollout GIF per world (GIF_WORLDS: only these world indices)
  OUT=FILE the printed JSON line appended to FILE as well
  REST=N   after the fling's own settling, settle up to N frames more before judging (so that
           a garment still moving is judged at rest)
"""

import json
import os
import sys
import time

import numpy as np
from omegaconf import OmegaConf

from ugm import conf
from ugm._atomic import save_npz
from ugm.garments import make_garment
from ugm.sim import metrics
from ugm.sim.config import SimConfig
from ugm.sim.demo import FrameRecorder, write_animation
from ugm.sim.sim import GarmentSim

PROFILES = {  # name -> (compose overrides, garment resolution, default seeds)
    "cpu": (["sim=cpu"], "tiny", "1000000 1000001 1000002 1000003"),
    "default": ([], "default", "2000000 2000001 2000002 2000003"),
}

start, pair, overrides = sys.argv[1], sys.argv[2], sys.argv[3:]
if start not in ("flat", "rand", "both"):
    sys.exit(f"START must be flat, rand or both, got {start!r}")
profile = os.environ.get("PROFILE", "cpu")
if profile not in PROFILES:
    sys.exit(f"PROFILE must be one of {sorted(PROFILES)}, got {profile!r}")
profile_overrides, resolution, profile_seeds = PROFILES[profile]
rest = os.environ.get("REST", "0")
if not rest.isdigit():
    sys.exit(f"REST must be a whole number of frames, got {rest!r}")
rest = int(rest)
seeds = [int(s) for s in os.environ.get("SEEDS", profile_seeds).split()]
cfg = conf.compose("train", [*profile_overrides, *(f"sim.{kv}" for kv in overrides)])
config = SimConfig.from_dict(OmegaConf.to_container(cfg.sim, resolve=True))
tops = [make_garment("tops", seed=s, resolution=resolution) for s in seeds]
garments = tops * 2 if start == "both" else tops
starts = (["rand"] * len(tops) + ["flat"] * len(tops)) if start == "both" else [start] * len(tops)
t_build = time.time()
sim = GarmentSim(garments, config=config)
t0 = time.time()
rand_worlds = [w for w, s in enumerate(starts) if s == "rand"]
if rand_worlds:
    path = os.environ.get("STATES")
    if path and os.path.exists(path):
        saved = np.load(path)
        if [int(s) for s in saved["seeds"]] != seeds:
            sys.exit(
                f"STATES {path} holds the states of seeds {saved['seeds'].tolist()}, not {seeds}"
            )
        states = [saved[f"q{i}"] for i in range(len(seeds))]
    else:
        sim.random_deform(3, seed=0)  # each world its own moves (GarmentSim._world_rng)
        q = sim.positions()
        states = [q[w] for w in rand_worlds]
        if path:
            save_npz(path, {f"q{i}": s for i, s in enumerate(states)} | {"seeds": np.array(seeds)})
    positions = [None] * sim.world_count
    for i, w in enumerate(rand_worlds):
        positions[w] = states[i]
    for w, s in enumerate(starts):
        if s == "flat":
            positions[w] = garments[w].vertices
    sim.set_positions(positions)
t_fling = time.time()
q = sim.positions()
before = [metrics.coverage(q[w], g) for w, g in enumerate(garments)]
names = pair.split(",") if "," in pair else [f"left_{pair}", f"right_{pair}"]
pick = np.stack([np.stack([q[w][g.keypoints[n]] for n in names]) for w, g in enumerate(garments)])
gif_worlds = os.environ.get("GIF_WORLDS")
gif_worlds = [int(w) for w in gif_worlds.split()] if gif_worlds else range(len(garments))
recorder = FrameRecorder(sim, gif_worlds, every=3) if os.environ.get("GIF") else None
if recorder:
    sim.frame_callbacks.append(recorder)
results = sim.fling(pick)
rest_frames = sim.settle(max_frames=rest)
q = sim.positions()
after = [metrics.coverage(q[w], g) for w, g in enumerate(garments)]
t_end = time.time()
line = json.dumps(
    {
        "profile": profile,
        "start": starts,
        "pair": pair,
        "overrides": overrides,
        "before": [round(c, 3) for c in before],
        "after": [round(c, 3) for c in after],
        "mean_after": {
            s: round(float(np.mean([a for a, t in zip(after, starts, strict=True) if t == s])), 3)
            for s in dict.fromkeys(starts)
        },
        "above_0.85": int(sum(c > 0.85 for c in after)),
        "centre_after": [
            np.round(q[w][:, :2].mean(axis=0), 2).tolist() for w in range(len(garments))
        ],
        "lowest_point": [
            round(r.measured["lowest_point"], 3) if r.measured else None for r in results
        ],
        "swing_speed": max(
            (r.measured["swing_speed"] for r in results if r.measured), default=None
        ),
        "rest_speed": [round(float(np.linalg.norm(v, axis=1).max()), 3) for v in sim.velocities()],
        "reasons": [r.reason for r in results if not r.valid],
        "build_s": round(t0 - t_build),
        "states_s": round(t_fling - t0),
        "fling_s": round(t_end - t_fling),
        "frames": int(sim.frames_simulated),
        "rest_frames": rest_frames,
    }
)
print(line, flush=True)
if os.environ.get("OUT"):
    with open(os.environ["OUT"], "a") as f:
        f.write(line + "\n")
if recorder:  # after the line: rendering default-resolution frames takes minutes
    recorder.keep(sim)
    name = "-".join([pair, *overrides]).replace("/", "_")
    for w in recorder.frames:
        out = f"{os.environ['GIF']}/{starts[w]}-{seeds[w % len(seeds)]}-{name}.gif"
        write_animation(recorder.frames[w], garments[w], out)

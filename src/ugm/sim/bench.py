"""``make bench-sim`` (``python -m ugm.sim.bench``): simulator speed on the current device.

Prints, for 1 and many worlds of full-size tops (self-contact on, the default sim settings):
substeps/s, particle-substeps/s (all worlds together), frames/s, and self-play samples/s (one
random pick-and-place including settling, plus one 10,000-point observation, per world).

    python -m ugm.sim.bench --device cuda:0 --worlds 1 16 64
    python -m ugm.sim.bench --device cpu --worlds 1 --resolution tiny
"""

from __future__ import annotations

import argparse
import json
import time

import warp as wp

from ugm.garments import make_garment
from ugm.sim.config import SimConfig
from ugm.sim.sim import GarmentSim


def _sync(device: str) -> None:
    wp.synchronize_device(device)


def bench(worlds: int, *, device: str, resolution, frames: int, samples: bool) -> dict:
    garments = [make_garment("tops", seed=s, resolution=resolution) for s in range(worlds)]
    sim = GarmentSim(garments, config=SimConfig(device=device))
    cfg = sim.config
    particles = sim.model.particle_count
    # a crumpled state has more self-contact than a flat one: time stepping on a dropped one
    sim.drop(height=0.5, seed=0, settle=False)
    sim.settle(max_frames=2)  # compile and capture
    _sync(device)
    start = time.perf_counter()
    sim.step(frames)
    _sync(device)
    seconds = time.perf_counter() - start
    substeps = frames * cfg.substeps / seconds
    row = {
        "device": device,
        "worlds": worlds,
        "particles": particles,
        "substeps_per_s": substeps,
        "particle_substeps_per_s": substeps * particles,
        "frames_per_s": frames / seconds,
        "substeps_per_frame": cfg.substeps,
        "iterations": cfg.iterations,
    }
    if samples:
        sim.reset()
        start = time.perf_counter()
        results = sim.random_deform(1, seed=1)
        sim.observe(10_000, seed=1)
        _sync(device)
        seconds = time.perf_counter() - start
        valid = sum(r.valid for r in results)
        row |= {
            "sample_seconds": seconds,
            "samples_per_s": valid / seconds,
            "sample_frames": results[0].frames,
        }
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m ugm.sim.bench")
    parser.add_argument("--device", default="cuda:0" if wp.is_cuda_available() else "cpu")
    parser.add_argument("--worlds", type=int, nargs="+", default=None)
    parser.add_argument("--resolution", default="default")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--no-samples", action="store_true", help="skip the self-play timing")
    parser.add_argument("--json", default=None, help="also write the rows to this file")
    args = parser.parse_args(argv)
    worlds = args.worlds or ([1, 16, 64] if args.device.startswith("cuda") else [1])
    rows = []
    for w in worlds:
        rows.append(
            bench(
                w,
                device=args.device,
                resolution=args.resolution,
                frames=args.frames,
                samples=not args.no_samples,
            )
        )
        print(json.dumps(rows[-1]), flush=True)
    name = wp.get_device(args.device).name
    print(f"\n{name}, tops at resolution {args.resolution}, VBD self-contact on")
    print("| worlds | particles | substeps/s | particle-substeps/s | frames/s | samples/s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['worlds']} | {r['particles']} | {r['substeps_per_s']:.1f} | "
            f"{r['particle_substeps_per_s']:.3g} | {r['frames_per_s']:.2f} | "
            f"{r.get('samples_per_s', float('nan')):.2f} |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

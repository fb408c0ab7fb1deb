"""``make audit-sim`` (``python -m ugm.sim.audit``): does the simulator keep its physics honest?

Each round crumples ``--worlds`` tops (``--moves`` random pick-and-place moves, as self-play
makes them), flings each by a random pair of its keypoints (shoulders, sleeve ends or hem
corners), lets it fall for ``--fall-seconds`` after the release, then drops every top from a
random height. Per world and round it checks what a speed-up must not give away:

- layers in order: the front/back order of every flat-state vertex-triangle pair
  (``metrics.layer_order``, the particles a gripper held left out) after the crumple, the fling
  and the drop (``crossed_*`` of the ``checked_*`` pairs still over their triangle);
- no cloth through cloth: the mesh's edges that pass through one of its triangles more than
  two mesh rings away (``metrics.self_intersections``; ``intersections_*``), at the same
  three points: the layer check sees only flat-state pairs still stacked, this sees any;
- not pinned: a flung garment's mean height ``--fall-seconds`` after the release is at most
  ``--pinned-height`` (a crumpled tiny top at rest sits at 0.03-0.11 m), so nothing but the
  table holds it up;
- at rest: after the crumple's and the drop's settling (``settle_frames``), the mean particle
  speed is at most ``--rest-speed`` (0.02 m/s), so that what self-play observes is a resting
  garment;
- not diverged (``GarmentSim.diverged``: a NaN or a particle faster than ``explode_speed``).

It prints the counts with 95% Wilson intervals, writes one JSON row per world and round
(``--out``) and a picture of every flung garment's height after the fall (``--png``).

    python -m ugm.sim.audit --device cuda:0 --worlds 100
    python -m ugm.sim.audit --device cpu --profile cpu --resolution tiny --worlds 4 --rounds 2
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from ugm._atomic import write_atomic
from ugm._stats import wilson_interval
from ugm.garments import make_garment
from ugm.sim import metrics
from ugm.sim.bench import add_sim_arguments, sim_arguments, sim_config
from ugm.sim.config import SimConfig
from ugm.sim.sim import GarmentSim

__all__ = ["audit", "main"]

FLING_PAIRS = ("shoulder", "sleeve_end", "hem_corner")
DROP_HEIGHT = (0.3, 0.6)  # m, as self-play's drops


def audit(
    *,
    config: SimConfig,
    worlds: int,
    rounds: int,
    resolution: str,
    moves: int = 2,
    fall_seconds: float = 2.0,
    pinned_height: float = 0.15,
    rest_speed: float = 0.02,
    seed: int = 0,
    progress=print,
) -> list[dict]:
    """Runs the audit; returns one row per world and round (see the module docstring).

    Args:
        config: the simulator settings.
        worlds: tops at once (seeds ``seed``...), one simulator.
        rounds: crumple-fling-drop rounds, each from the flat state.
        resolution: the tops' mesh resolution.
        moves: random pick-and-place moves of each crumple.
        fall_seconds: free frames after a fling's release before the pinned check, s.
        pinned_height: mean height above which a flung garment counts as pinned, m.
        rest_speed: mean particle speed above which a settled garment counts as moving, m/s.
        progress: called with a line after each phase (crumple, fling, drop) of every round.
    """
    garments = [make_garment("tops", seed=seed + w, resolution=resolution) for w in range(worlds)]
    pairs = [metrics.layer_pairs(g) for g in garments]
    sim = GarmentSim(garments, config=config)
    fall_frames = math.ceil(fall_seconds * sim.config.fps)
    rows = []
    for r in range(rounds):
        start = time.perf_counter()
        rng = np.random.default_rng([seed, r])
        sim.reset()
        sim.random_deform(moves, seed=[int(s) for s in rng.integers(2**31, size=worlds)])
        crumpled = _layers(sim, garments, pairs)
        crumpled_speed = _mean_speeds(sim)
        progress(f"round {r + 1}/{rounds}: crumpled, {time.perf_counter() - start:.0f} s")
        q = sim.positions()
        names = [FLING_PAIRS[i] for i in rng.integers(len(FLING_PAIRS), size=worlds)]
        pick = np.stack(
            [
                [q[w][g.keypoints[f"{side}_{n}"]] for side in ("left", "right")]
                for w, (g, n) in enumerate(zip(garments, names, strict=True))
            ]
        )
        flung = sim.fling(pick, settle=False)
        sim.step(fall_frames)
        q = sim.positions()
        heights = [float(p[:, 2].mean()) for p in q]
        after_fling = _layers(sim, garments, pairs)
        progress(f"round {r + 1}/{rounds}: flung, {time.perf_counter() - start:.0f} s")
        height = float(rng.uniform(*DROP_HEIGHT))
        sim.drop(height=height, seed=[int(s) for s in rng.integers(2**31, size=worlds)])
        after_drop = _layers(sim, garments, pairs)
        dropped_speed = _mean_speeds(sim)
        for w in range(worlds):
            rows.append(
                {
                    "round": r,
                    "world": w,
                    "garment_seed": garments[w].seed,
                    "fling_pair": names[w],
                    "fling_valid": flung[w].valid,
                    "fling_reason": flung[w].reason,
                    "mean_height_after_fall": heights[w],
                    "pinned": flung[w].valid and heights[w] > pinned_height,
                    "drop_height": height,
                    "mean_speed_after_crumple": crumpled_speed[w],
                    "mean_speed_after_drop": dropped_speed[w],
                    "moving_after_crumple": crumpled_speed[w] > rest_speed,
                    "moving_after_drop": dropped_speed[w] > rest_speed,
                    "crossed_after_crumple": crumpled[w][0],
                    "checked_after_crumple": crumpled[w][1],
                    "intersections_after_crumple": crumpled[w][2],
                    "crossed_after_fling": after_fling[w][0],
                    "checked_after_fling": after_fling[w][1],
                    "intersections_after_fling": after_fling[w][2],
                    "crossed_after_drop": after_drop[w][0],
                    "checked_after_drop": after_drop[w][1],
                    "intersections_after_drop": after_drop[w][2],
                    "diverged": bool(sim.diverged[w]),
                }
            )
        pinned = sum(row["pinned"] for row in rows[-worlds:])
        progress(
            f"round {r + 1}/{rounds}: dropped; {pinned} of {worlds} flings pinned, "
            f"{time.perf_counter() - start:.0f} s"
        )
    return rows


def _layers(sim: GarmentSim, garments, pairs) -> list[tuple[int, int, int]]:
    """Each world's (crossed, checked) layer pairs now (held particles left out) and its
    self-intersections ((-1, 0, -1): diverged)."""
    held = sim.held_particles()
    out = []
    for w, (g, q) in enumerate(zip(garments, sim.positions(), strict=True)):
        if sim.diverged[w]:
            out.append((-1, 0, -1))
            continue
        order = metrics.layer_order(g, q, pairs=pairs[w], exclude=held[w])
        out.append((order.crossed, order.pairs, metrics.self_intersections(g, q)))
    return out


def _mean_speeds(sim: GarmentSim) -> list[float]:
    """Each world's mean particle speed now, m/s."""
    return [float(np.linalg.norm(v, axis=1).mean()) for v in sim.velocities()]


def summary(rows: list[dict]) -> list[tuple[str, int, int]]:
    """(check, worlds that failed it, worlds checked) for each check."""
    flung = [r for r in rows if r["fling_valid"]]
    return [
        ("layers crossed after the crumple", sum(r["crossed_after_crumple"] > 0 for r in rows), len(rows)),
        ("layers crossed after the fling", sum(r["crossed_after_fling"] > 0 for r in rows), len(rows)),
        ("layers crossed after the drop", sum(r["crossed_after_drop"] > 0 for r in rows), len(rows)),
        ("cloth through cloth after the crumple", sum(r["intersections_after_crumple"] > 0 for r in rows), len(rows)),
        ("cloth through cloth after the fling", sum(r["intersections_after_fling"] > 0 for r in rows), len(rows)),
        ("cloth through cloth after the drop", sum(r["intersections_after_drop"] > 0 for r in rows), len(rows)),
        ("flung garment pinned in mid-air", sum(r["pinned"] for r in flung), len(flung)),
        ("still moving after the crumple settled", sum(r["moving_after_crumple"] for r in rows), len(rows)),
        ("still moving after the drop settled", sum(r["moving_after_drop"] for r in rows), len(rows)),
        ("fling refused or failed", len(rows) - len(flung), len(rows)),
        ("world diverged", sum(r["diverged"] for r in rows), len(rows)),
    ]  # fmt: skip


def _picture(rows: list[dict], pinned_height: float, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heights = np.array([r["mean_height_after_fall"] for r in rows if r["fling_valid"]])
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.hist(heights, bins=np.linspace(0, max(0.5, heights.max(initial=0) + 0.02), 40))
    ax.axvline(pinned_height, color="r", ls="--", label=f"pinned above {pinned_height} m")
    ax.set_xlabel("mean height after the fall, m")
    ax.set_ylabel("flung garments")
    ax.legend()
    fig.tight_layout()
    write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=120))
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m ugm.sim.audit", description=__doc__.split("\n\n")[0]
    )
    add_sim_arguments(parser)
    parser.add_argument("--worlds", type=int, default=None, help="tops at once (100 gpu, 4 cpu)")
    parser.add_argument("--rounds", type=int, default=1, help="crumple-fling-drop rounds")
    parser.add_argument("--moves", type=int, default=2, help="pick-and-place moves a crumple")
    parser.add_argument("--fall-seconds", type=float, default=2.0, help="s after a release")
    parser.add_argument("--pinned-height", type=float, default=0.15, help="m, mean height")
    parser.add_argument("--rest-speed", type=float, default=0.02, help="m/s, mean speed")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the rows to this JSON file")
    parser.add_argument("--png", default=None, help="write the heights' histogram here")
    args = parser.parse_args(argv)
    args.device, profile, resolution = sim_arguments(args)
    worlds = args.worlds or (100 if args.device.startswith("cuda") else 4)
    if worlds < 1 or args.rounds < 1 or args.moves < 0:
        parser.error("--worlds and --rounds must be >= 1, --moves >= 0")
    if not (args.fall_seconds > 0 and args.pinned_height > 0 and args.rest_speed > 0):
        parser.error("--fall-seconds, --pinned-height and --rest-speed must be > 0")
    config = sim_config(profile, args.set, device=args.device)
    print(
        f"sim={profile} {' '.join(args.set)} on {args.device}: {worlds} {resolution} tops",
        flush=True,
    )
    start = time.perf_counter()
    rows = audit(
        config=config,
        worlds=worlds,
        rounds=args.rounds,
        resolution=resolution,
        moves=args.moves,
        fall_seconds=args.fall_seconds,
        pinned_height=args.pinned_height,
        rest_speed=args.rest_speed,
        seed=args.seed,
        progress=lambda line: print(line, flush=True),
    )
    if args.out:
        write_atomic(args.out, lambda f: f.write(json.dumps(rows, indent=1)), binary=False)
    if args.png:
        _picture(rows, args.pinned_height, args.png)
    print(f"\n{len(rows)} world-rounds in {time.perf_counter() - start:.0f} s")
    print("| check | failed | of | rate [95% CI] |")
    print("| --- | ---: | ---: | --- |")
    for check, failed, n in summary(rows):
        low, high = wilson_interval(failed, n)
        rate = failed / n if n else float("nan")
        print(f"| {check} | {failed} | {n} | {rate:.3f} [{low:.3f}, {high:.3f}] |")


if __name__ == "__main__":
    main()

"""``make bench-selfplay`` (``python -m ugm.data.bench``): self-play samples per second.

One sample is one move (a random pick-and-place or, with ``drop_probability``, a drop),
settled, plus an observation of ``--points`` points, as ``ugm-generate`` makes them. The same
garments and seeds run twice in one simulator of ``--worlds`` tops: with ``recycle`` (each world
starts its next move as soon as its own has settled) and in lockstep (every world waits for the
slowest), so the gain of recycling shows on this machine.

    python -m ugm.data.bench --device cuda:0 --worlds 64 --states 3
    python -m ugm.data.bench --device cpu --profile cpu --resolution tiny --worlds 4 --states 3
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from omegaconf import OmegaConf

from ugm import conf
from ugm._atomic import write_atomic
from ugm.data.garment_set import make_garment_set
from ugm.data.selfplay import SelfPlayConfig, _simulate_batch
from ugm.sim.bench import add_sim_arguments, sim_arguments

__all__ = ["bench", "main"]


def bench(
    *,
    worlds: int,
    states: int,
    points: int,
    profile: str,
    resolution: str,
    device: str,
    recycle: bool,
    overrides: list[str] = (),
) -> dict:
    """One row: ``states`` moves in each of ``worlds`` tops (seeds 0...) under the
    ``sim=<profile>`` config with ``overrides`` (keys relative to ``sim``) on ``device``."""
    cfg = conf.compose("train", [f"sim={profile}", *(f"sim.{o}" for o in overrides)])
    sim_config = OmegaConf.to_container(cfg.sim, resolve=True) | {"device": device}
    selfplay = OmegaConf.to_container(cfg.data.selfplay, resolve=True)
    config = SelfPlayConfig.from_dict(
        selfplay | {"states": states, "points": points, "worlds": worlds, "recycle": recycle}
    )
    with tempfile.TemporaryDirectory() as tmp:
        garments = make_garment_set(
            "tops", {"train": worlds}, root=Path(tmp) / "garments", resolution=resolution,
            progress=False,
        )  # fmt: skip
        batch = [(g, Path(tmp) / "shards" / g.name, states) for g in garments.splits["train"]]
        done = _simulate_batch(batch, sim_config, config)
    return {
        "device": device,
        "profile": profile,
        "overrides": list(overrides),
        "resolution": resolution,
        "worlds": worlds,
        "states": states,
        "points": points,
        "recycle": recycle,
        **done,
        "samples_per_s": done["moves"] / done["play_s"],
        "world_frames_per_move": done["frames"] * worlds / done["moves"],
        "frames_per_s": done["frames"] / done["play_s"],
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m ugm.data.bench", description=__doc__.split("\n\n")[0]
    )
    add_sim_arguments(parser)
    parser.add_argument("--worlds", type=int, default=None, help="tops at once (64 gpu, 2 cpu)")
    parser.add_argument("--states", type=int, default=3, help="moves per top")
    parser.add_argument("--points", type=int, default=10_000, help="observed points per sample")
    parser.add_argument("--out", default=None, help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    args.device, profile, resolution = sim_arguments(args)
    worlds = args.worlds or (64 if args.device.startswith("cuda") else 2)
    if worlds < 1 or args.states < 1 or args.points < 1:
        parser.error("--worlds, --states and --points must be >= 1")
    rows = []
    for recycle in (True, False):
        rows.append(
            bench(
                worlds=worlds,
                states=args.states,
                points=args.points,
                profile=profile,
                resolution=resolution,
                device=args.device,
                recycle=recycle,
                overrides=args.set,
            )
        )
        if args.out:  # after every row, so a run cut short keeps what it measured
            write_atomic(args.out, lambda f: f.write(json.dumps(rows, indent=1)), binary=False)
    print(f"\nsim={rows[0]['profile']} {' '.join(args.set)} on {args.device}, {worlds} "
          f"{rows[0]['resolution']} tops x {args.states} moves, {args.points} points a sample")  # fmt: skip
    print("| schedule | frames | world-frames per move | build s | play s | samples/s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(
            f"| {'recycle' if r['recycle'] else 'lockstep'} | {r['frames']} | "
            f"{r['world_frames_per_move']:.1f} | {r['build_s']:.1f} | {r['play_s']:.1f} | "
            f"{r['samples_per_s']:.3f} |"
        )


if __name__ == "__main__":
    main()

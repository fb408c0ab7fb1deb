"""``ugm-sim-demo``: run one primitive on one garment and write a rollout animation.

    ugm-sim-demo --category tops --action fling --out fling.gif
    ugm-sim-demo --category dress --action hang --resolution tiny --sim cpu --out hang.gif

Each frame shows the garment from above (coloured by template coordinates) and from the side,
so a person can judge the physics.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ugm.garments import CATEGORIES, RESOLUTIONS, make_garment, template_colors

ACTIONS = ("pick_place", "fling", "drop", "hang", "random_deform")


def _sim_config(profile: str, *, rack: bool, device: str, rod_radius: float | None = None):
    from omegaconf import OmegaConf

    from ugm import conf
    from ugm.sim import SimConfig

    cfg = conf.compose("train", [f"sim={profile}"])
    values = OmegaConf.to_container(cfg.sim, resolve=True)
    values["device"] = device
    if rack:
        values["rack"] = {} if rod_radius is None else {"rod_radius": rod_radius}
    return SimConfig.from_dict(values)


class FrameRecorder:
    """A ``GarmentSim.frame_callbacks`` entry that keeps the positions of some worlds.

    Args:
        sim: the simulator (the worlds' current positions are the first frame).
        worlds: world indices to keep.
        every: keep every n-th simulated frame.

    Attributes:
        frames: world -> list of (V, 3) positions, metres.
    """

    def __init__(self, sim, worlds, *, every: int = 2) -> None:
        if every < 1:
            raise ValueError(f"every must be >= 1 frame, got {every!r}")
        self.every = every
        q = sim.positions()
        self.frames: dict[int, list[np.ndarray]] = {int(w): [q[w]] for w in worlds}

    def __call__(self, sim) -> None:
        if self.frames and sim.frames_simulated % self.every == 0:
            self.keep(sim)

    def keep(self, sim) -> None:
        """Adds the current positions of the recorded worlds (e.g. the final state)."""
        q = sim.positions()
        for w, frames in self.frames.items():
            frames.append(q[w])


def record(sim, action: str, *, every: int = 2, seed: int = 0) -> tuple[list[np.ndarray], list]:
    """Runs ``action`` on world 0 of ``sim``, keeping world 0's positions every ``every``
    frames. Returns the frames (each (V, 3) metres) and the action's results."""
    recorder = FrameRecorder(sim, [0], every=every)
    sim.frame_callbacks.append(recorder)
    try:
        g, q = sim.garments[0], sim.positions()[0]
        kp = g.keypoints
        if action == "drop":
            results = sim.drop(height=1.0, seed=seed)
        elif action == "random_deform":
            results = sim.random_deform(3, seed=seed)
        elif action == "fling":
            names = _pair(
                g, ("left_shoulder", "right_shoulder"), ("left_waist_corner", "right_waist_corner")
            )
            results = sim.fling(np.stack([q[[kp[n] for n in names]]]))
        elif action == "hang":
            name = "neck_back_center" if "neck_back_center" in kp else "waist_back_center"
            results = sim.hang(q[[kp[name]]][None])
        else:
            name = _pair(g, ("left_sleeve_end",), ("left_leg_outer_hem",))[0]
            target = _pair(g, ("right_hem_corner",), ("right_leg_outer_hem",))[0]
            place = q[[kp[target]]][None].copy()
            results = sim.pick_place(q[[kp[name]]][None], place)
    finally:
        sim.frame_callbacks.remove(recorder)
    recorder.keep(sim)
    return recorder.frames[0], results


def _pair(garment, upper, lower):
    return upper if upper[0] in garment.keypoints else lower


def write_animation(
    frames: list[np.ndarray], garment, out: str | Path, *, rack=None, fps: float = 15.0
) -> Path:
    """Writes a GIF: top view (left) and side view from -x (right) of each (V, 3) frame."""
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    colors = template_colors(garment.template[garment.faces].mean(axis=1))
    allq = np.concatenate(frames)
    lo, hi = allq.min(axis=0) - 0.05, allq.max(axis=0) + 0.05
    if rack is not None:
        hi[2] = max(hi[2], rack.rod_height + 0.1)
    images = []
    for k, q in enumerate(frames):
        fig, (top, side) = plt.subplots(1, 2, figsize=(9, 4.5))
        tri = q[garment.faces]
        order = np.argsort(tri[:, :, 2].mean(axis=1))
        top.add_collection(
            PolyCollection(tri[order, :, :2], facecolors=colors[order], edgecolors="none")
        )
        top.set_xlim(lo[0], hi[0]), top.set_ylim(lo[1], hi[1]), top.set_aspect("equal")
        top.set_title("top view (x right, y up)", fontsize=9)
        order = np.argsort(-tri[:, :, 0].mean(axis=1))  # seen from -x: far faces first
        side.add_collection(
            PolyCollection(tri[order][:, :, 1:], facecolors=colors[order], edgecolors="none")
        )
        side.axhline(0.0, color="0.3", lw=1)
        if rack is not None:
            side.add_patch(plt.Circle((rack.rod_y, rack.rod_height), rack.rod_radius, color="k"))
        side.set_xlim(lo[1], hi[1]), side.set_ylim(min(lo[2], -0.02), hi[2])
        side.set_aspect("equal")
        side.set_title(f"side view (y right, z up)   frame {k}", fontsize=9)
        fig.tight_layout()
        fig.canvas.draw()
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        plt.close(fig)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(out, images, duration=1.0 / fps, loop=0)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ugm-sim-demo", description=__doc__.splitlines()[0])
    parser.add_argument("--category", choices=CATEGORIES, default="tops")
    parser.add_argument("--action", choices=ACTIONS, default="fling")
    parser.add_argument("--seed", type=int, default=0, help="garment seed")
    parser.add_argument("--resolution", default="default", help=f"{list(RESOLUTIONS)} or metres")
    parser.add_argument("--sim", default="default", help="conf/sim profile (default, cpu)")
    parser.add_argument("--device", default="cpu", help="warp device, e.g. cuda:0")
    parser.add_argument("--every", type=int, default=2, help="keep every n-th frame")
    parser.add_argument("--rod-radius", type=float, default=None, help="rack rod radius, m")
    parser.add_argument("--out", default="rollout.gif")
    args = parser.parse_args(argv)
    resolution = args.resolution if args.resolution in RESOLUTIONS else float(args.resolution)
    from ugm.sim import GarmentSim

    try:
        garment = make_garment(args.category, seed=args.seed, resolution=resolution)
        config = _sim_config(
            args.sim, rack=args.action == "hang", device=args.device, rod_radius=args.rod_radius
        )
        sim = GarmentSim([garment], config=config)  # raises on a rod too thin for the mesh
    except ValueError as err:
        print(f"ugm-sim-demo: {err}", file=sys.stderr)
        return 2
    frames, results = record(sim, args.action, every=args.every, seed=args.seed)
    path = write_animation(frames, garment, args.out, rack=config.rack)
    print(f"{args.action}: {results[0]}; wrote {path} ({len(frames)} frames)")
    return 0 if results[0].valid else 1


if __name__ == "__main__":
    raise SystemExit(main())

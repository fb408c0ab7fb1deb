"""``ugm-garments``: draw a grid of procedural garments, coloured by template coordinates.

ugm-garments --category tops -n 16 --out garments.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ugm.garments._src.garment import Garment, template_colors
from ugm.garments._src.make import CATEGORIES, RESOLUTIONS, make_garment


def draw_grid(garments: list[Garment], out: str | Path, *, labels: bool = True) -> Path:
    """Writes a PNG grid of garments seen from above (front layer on top), faces coloured by
    template coordinates (red = x, green = y, blue = layer), keypoints marked and labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    cols = int(np.ceil(np.sqrt(len(garments))))
    rows = int(np.ceil(len(garments) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.6 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, g in zip(axes.ravel(), garments, strict=False):
        tris = g.vertices[g.faces]  # (F, 3, 3)
        order = np.argsort(tris[:, :, 2].mean(axis=1))  # painter's order: back layer first
        colors = template_colors(g.template[g.faces].mean(axis=1))
        ax.add_collection(
            PolyCollection(tris[order, :, :2], facecolors=colors[order], edgecolors="none")
        )
        outline = g.vertices[g.on_seam]
        ax.plot(outline[:, 0], outline[:, 1], ".", color="0.2", ms=1.0)
        for name, vid in g.keypoints.items():
            x, y, _ = g.vertices[vid]
            ax.plot(x, y, "o", ms=4, mfc="white", mec="black", mew=0.8)
            if labels:
                ax.annotate(
                    name.replace("_", " "),
                    (x, y),
                    fontsize=5.5,
                    xytext=(3, 3),
                    textcoords="offset points",
                )
        style = ", ".join(
            f"{k}={v:.2f}"
            for k, v in g.shape.items()
            if k in ("sleeve_length", "leg_length", "skirt_length", "body_length")
        )
        name = f"imported {g.source}" if g.source else f"seed {g.seed}"
        ax.set_title(f"{g.category} {name}: {len(g.vertices)} verts\n{style}", fontsize=8)
        ax.set_aspect("equal")
        ax.autoscale_view()
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def parse_resolution(parser: argparse.ArgumentParser, value: str) -> str | float:
    """``--resolution``: one of ``RESOLUTIONS`` or an edge length in metres."""
    if value in RESOLUTIONS:
        return value
    try:
        return float(value)
    except ValueError:
        parser.error(f"--resolution {value!r} is neither {list(RESOLUTIONS)} nor a number")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ugm-garments", description="Draw procedural garments coloured by template frame."
    )
    parser.add_argument("--category", choices=CATEGORIES, default="tops")
    parser.add_argument("-n", type=int, default=16, help="how many garments (seeds start..)")
    parser.add_argument("--start", type=int, default=0, help="first seed")
    parser.add_argument(
        "--resolution",
        default="default",
        help=f"one of {list(RESOLUTIONS)} or an edge length in metres",
    )
    parser.add_argument("--out", default="garments.png", help="PNG file to write")
    parser.add_argument("--no-labels", action="store_true", help="mark keypoints, no names")
    args = parser.parse_args(argv)
    if args.n < 1:
        parser.error(f"-n must be at least 1, got {args.n}")
    resolution = parse_resolution(parser, args.resolution)
    try:
        garments = [
            make_garment(args.category, seed=s, resolution=resolution)
            for s in range(args.start, args.start + args.n)
        ]
    except ValueError as err:
        print(f"ugm-garments: {err}", file=sys.stderr)
        return 2
    path = draw_grid(garments, args.out, labels=not args.no_labels)
    print(f"wrote {path} ({len(garments)} {args.category})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

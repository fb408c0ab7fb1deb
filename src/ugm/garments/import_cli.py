"""``ugm-import``: a garment mesh from a file becomes a ugm garment (.npz), with a picture.

    ugm-import shirt.obj --category tops --out shirt.npz
    ugm-import scene.usda --category trousers --units cm --out trousers.npz --picture t.png
    ugm-import meshes/ --category tops --out garments/      # every mesh file in a directory

The picture puts the import, coloured by its template coordinates, beside a procedural
garment of the category; a directory of imports is a garment set (``data.garments.source``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from ugm.garments._src.importing import import_garment
from ugm.garments._src.make import CATEGORIES, RESOLUTIONS, make_garment
from ugm.garments._src.read import SUFFIXES, UNITS, GarmentImportError
from ugm.garments.cli import draw_grid, parse_resolution


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ugm-import",
        description="Import garment meshes (worn or flat; any size, units, orientation) as "
        f"ugm garments. Formats: {', '.join(SUFFIXES)} (USD needs pip install 'ugm[usd]').",
    )
    parser.add_argument("path", type=Path, help="a mesh file, or a directory of them")
    parser.add_argument("--category", choices=CATEGORIES, required=True)
    parser.add_argument("--units", choices=["auto", *UNITS], default="auto")
    parser.add_argument(
        "--resolution",
        default="default",
        help=f"one of {list(RESOLUTIONS)} or an edge length in metres (as make_garment)",
    )
    parser.add_argument(
        "--out", type=Path, required=True, help=".npz file (a directory for a directory)"
    )
    parser.add_argument("--picture", type=Path, help="PNG: the import beside a procedural one")
    parser.add_argument(
        "--any-category", action="store_true", help="import even if the outline fits badly"
    )
    args = parser.parse_args(argv)
    resolution = parse_resolution(parser, args.resolution)
    if args.path.is_dir():
        files = sorted(p for p in args.path.iterdir() if p.suffix.lower() in SUFFIXES)
        if not files:
            print(f"ugm-import: {args.path} holds no {', '.join(SUFFIXES)} file", file=sys.stderr)
            return 2
        if args.out.suffix == ".npz":
            parser.error("--out must be a directory when PATH is a directory")
        outs = [args.out / f"{p.stem}.npz" for p in files]
    else:
        files, outs = [args.path], [args.out]
        if args.out.suffix != ".npz":
            parser.error(f"--out {args.out} must end in .npz")
    garments, failed = [], 0
    for path, out in tqdm(
        list(zip(files, outs, strict=True)), desc="import", unit="mesh", disable=len(files) < 2
    ):
        try:
            garment, report = import_garment(
                path,
                category=args.category,
                units=args.units,
                resolution=resolution,
                check_category=not args.any_category,
            )
        except GarmentImportError as err:
            print(f"ugm-import: {err}", file=sys.stderr)
            failed += 1
            continue
        garment.save(out)
        garments.append(garment)
        print(f"{report}\nwrote {out} ({garment})")
    if args.picture and garments:
        procedural = make_garment(args.category, seed=0, resolution=resolution)
        draw_grid([*garments[:8], procedural], args.picture)
        print(f"wrote {args.picture}")
    return 2 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``python -m ugm.garments.bench``: how long one garment takes to make, per category.

Prints a Markdown table (category, resolution, garments, mean vertices, ms per garment).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ugm.garments._src.make import CATEGORIES, RESOLUTIONS, make_garment


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m ugm.garments.bench")
    parser.add_argument("-n", type=int, default=50, help="garments per category and resolution")
    args = parser.parse_args(argv)
    for category in CATEGORIES:  # build each category's template frame outside the timing
        make_garment(category, seed=0, resolution="tiny")
    print("| category | resolution | garments | mean vertices | ms / garment |")
    print("| --- | --- | --- | --- | --- |")
    for category in CATEGORIES:
        for resolution in RESOLUTIONS:
            start = time.perf_counter()
            sizes = [
                len(make_garment(category, seed=s, resolution=resolution).vertices)
                for s in range(args.n)
            ]
            ms = 1000 * (time.perf_counter() - start) / args.n
            print(f"| {category} | {resolution} | {args.n} | {np.mean(sizes):.0f} | {ms:.1f} |")


if __name__ == "__main__":
    main()

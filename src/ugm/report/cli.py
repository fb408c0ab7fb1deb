"""``ugm-report``: Markdown results tables from offline wandb runs.

ugm-report [--runs DIR ...] [--out FILE.md] [--skip-bad]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from pathlib import Path

from tqdm import tqdm

from ugm.report._log import RunFileError, TruncatedRunWarning
from ugm.report._run import Run, find_runs, read_run
from ugm.report._tables import build_tables


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ugm-report",
        description="Write Markdown tables shaped like the paper's Tables 1-4 from offline "
        "wandb runs (ugm-evaluate, ugm-eval-corr and ugm-adapt runs).",
    )
    parser.add_argument(
        "--runs",
        nargs="+",
        default=["outputs"],
        metavar="DIR",
        help="directories searched, at any depth, for wandb offline-run-* directories "
        "(default: outputs)",
    )
    parser.add_argument(
        "--out", default=None, metavar="FILE.md", help="write here (default: print to stdout)"
    )
    parser.add_argument(
        "--skip-bad",
        action="store_true",
        help="leave corrupt run files out (named on stderr) instead of stopping",
    )
    args = parser.parse_args(argv)

    try:
        paths = sorted({p for root in args.runs for p in find_runs(root)})
    except ValueError as e:
        parser.error(str(e))
    if not paths:
        parser.error(
            f"no offline wandb runs (offline-run-*/run-*.wandb) under {', '.join(args.runs)}"
        )
    runs: list[Run] = []
    for path in tqdm(paths, desc="reading runs", unit="run", file=sys.stderr, leave=False):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TruncatedRunWarning)
            try:
                runs.append(read_run(path))
            except RunFileError as e:
                if not args.skip_bad:
                    print(f"ugm-report: {e} (pass --skip-bad to leave it out)", file=sys.stderr)
                    return 1
                print(f"ugm-report: skipping {e}", file=sys.stderr)
        for warning in caught:
            print(f"ugm-report: warning: {warning.message}", file=sys.stderr)

    sources = ", ".join(f"`{root}`" for root in args.runs)
    text = "# ugm results\n\n" + f"From {len(runs)} offline wandb runs under {sources}.\n\n"
    text += "\n".join(build_tables(runs).values())
    if args.out is None:
        sys.stdout.write(text)
    else:
        _write_atomic(Path(args.out), text)
        print(f"ugm-report: wrote {args.out} from {len(runs)} runs", file=sys.stderr)
    return 0


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(
        "w", dir=path.parent, prefix=f".{path.name}.", delete=False, encoding="utf-8"
    ) as f:
        f.write(text)
    os.replace(f.name, path)


if __name__ == "__main__":
    sys.exit(main())

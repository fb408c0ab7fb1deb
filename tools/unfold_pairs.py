"""Issue 11's grasp-pair table: every fling of one or more ``ugm-evaluate task=unfold`` runs,
grouped by the pair flung (coverage before and after each fling, from the runs'
``episodes.jsonl``), so that the tie-break (``task.params.prefer``) is chosen by what each pair's
flings did rather than by the few episodes' success.

    .venv/bin/python tools/unfold_pairs.py RUN_DIR [RUN_DIR ...]
    .venv/bin/python tools/unfold_pairs.py outputs/evaluate/unfold/tops-tiny/oracle-RAND-full-seed0-val

Prints a Markdown table: pair, flings, mean coverage before -> after, mean gain, flings that
gained, flings that ended above their run's success bar (``task.params.success_coverage``)."""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from ugm_tasks.unfold import UNFOLD


def flings(run_dir: Path) -> list[tuple[str, float, float, float]]:
    """(pair, coverage before, coverage after, the run's success bar) of every fling in the
    run's episodes (a run still being written: its unfinished last line is left out)."""
    path = run_dir / "episodes.jsonl"
    if not path.is_file():
        raise SystemExit(f"unfold_pairs: {run_dir} has no episodes.jsonl (not an ugm-evaluate run)")
    config = run_dir / "evaluation.json"
    params = json.loads(config.read_text())["task_params"]["params"] if config.is_file() else {}
    bar = params.get("success_coverage", UNFOLD.success_coverage)
    out = []
    for line in path.read_text().splitlines(keepends=True):
        if not line.endswith("\n"):
            continue
        info = json.loads(line).get("info", {})
        if "pairs" not in info:
            continue  # a failed episode or one that needed no fling
        coverage = [info["initial_coverage"], *info["coverages"]]
        out += [(p, coverage[k], coverage[k + 1], bar) for k, p in enumerate(info["pairs"])]
    return out


def main(argv: list[str]) -> None:
    if not argv:
        raise SystemExit(__doc__)
    by_pair = defaultdict(list)
    for run_dir in argv:
        for pair, *fling in flings(Path(run_dir)):
            by_pair[pair].append(fling)
    print("| pair | flings | mean coverage before -> after | mean gain | gained | above the bar |")
    print("| --- | ---: | --- | ---: | ---: | ---: |")
    rows = {pair: np.array(v) for pair, v in by_pair.items()}  # (flings, 3): before, after, bar
    gains = {pair: v[:, 1] - v[:, 0] for pair, v in rows.items()}
    for pair in sorted(rows, key=lambda pair: -gains[pair].mean()):
        v, gain = rows[pair], gains[pair]
        print(
            f"| {pair} | {len(v)} | {v[:, 0].mean():.3f} -> {v[:, 1].mean():.3f} | "
            f"{gain.mean():+.3f} | {(gain > 0).sum()} | {(v[:, 1] > v[:, 2]).sum()} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])

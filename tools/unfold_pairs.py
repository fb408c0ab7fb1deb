"""Issue 11's grasp-pair table: every fling of one or more ``ugm-evaluate task=unfold`` runs,
grouped by the pair flung (coverage before and after each fling, from the runs'
``episodes.jsonl``), so that the tie-break (``task.params.prefer``) is chosen by what each pair's
flings did rather than by the few episodes' success.

    .venv/bin/python tools/unfold_pairs.py RUN_DIR [RUN_DIR ...]
    .venv/bin/python tools/unfold_pairs.py outputs/evaluate/unfold/tops-tiny/oracle-RAND-full-seed0-val

Prints a Markdown table: pair, flings, mean coverage before -> after, mean gain, flings that
gained, flings that ended above the task's success bar (0.85)."""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

SUCCESS_COVERAGE = 0.85  # task/unfold.yaml's success_coverage


def flings(run_dir: Path) -> list[tuple[str, float, float]]:
    """(pair, coverage before, coverage after) of every fling in the run's episodes."""
    path = run_dir / "episodes.jsonl"
    if not path.is_file():
        raise SystemExit(f"unfold_pairs: {run_dir} has no episodes.jsonl (not an ugm-evaluate run)")
    out = []
    for line in path.read_text().splitlines():
        info = json.loads(line).get("info", {})
        if "pairs" not in info:
            continue  # a failed episode or one that needed no fling
        coverage = [info["initial_coverage"], *info["coverages"]]
        out += [(p, coverage[k], coverage[k + 1]) for k, p in enumerate(info["pairs"])]
    return out


def main(argv: list[str]) -> None:
    if not argv:
        raise SystemExit(__doc__)
    by_pair = defaultdict(list)
    for run_dir in argv:
        for pair, before, after in flings(Path(run_dir)):
            by_pair[pair].append((before, after))
    print("| pair | flings | mean coverage before -> after | mean gain | gained | above 0.85 |")
    print("| --- | ---: | --- | ---: | ---: | ---: |")
    rows = {pair: np.array(v) for pair, v in by_pair.items()}  # (flings, 2)
    for pair, v in sorted(rows.items(), key=lambda kv: -(kv[1][:, 1] - kv[1][:, 0]).mean()):
        gain = v[:, 1] - v[:, 0]
        print(
            f"| {pair} | {len(v)} | {v[:, 0].mean():.3f} -> {v[:, 1].mean():.3f} | "
            f"{gain.mean():+.3f} | {(gain > 0).sum()} | {(v[:, 1] > SUCCESS_COVERAGE).sum()} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])

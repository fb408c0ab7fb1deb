"""How many training batches a second the pair loader makes, on the shards of a self-play set.

    python tools/pair_loader_probe.py DATA_DIR [workers ...]

DATA_DIR is a self-play directory (its train/ holds the shards). Each row: a DataLoader of the
training settings (32 pairs, 10,000 points, 128 positives, all workers persistent) timed over
40 batches after 5 warm-up batches, so that a training run's it/s can be set against what its
data can feed (docs/benchmarks.md, issue 12).
"""

import sys
import time
from pathlib import Path

import torch

from ugm.data import Shard
from ugm.data.pairs import PairConfig, PairDataset

directory = Path(sys.argv[1])
shards = [Shard.load(p) for p in sorted((directory / "train").glob("*.npz"))]
print(f"{len(shards)} train shards, {shards[0].points.shape} stored points each")
for workers in [int(w) for w in sys.argv[2:]] or [12]:
    dataset = PairDataset(shards, PairConfig(positives=128), length=32 * 60)
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=32, num_workers=workers, persistent_workers=workers > 0
    )
    batches = iter(loader)
    for _ in range(5):
        next(batches)
    start = time.perf_counter()
    for _ in range(40):
        next(batches)
    rate = 40 / (time.perf_counter() - start)
    print(f"workers={workers}: {rate:.2f} batches/s ({1000 / rate:.0f} ms a batch)", flush=True)

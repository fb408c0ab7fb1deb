"""How much a correspondence checkpoint leans on the garment's orientation on the table (issue 12).

    python tools/yaw_probe.py MODEL.ckpt SELFPLAY_DIR [split] [pairs] [degrees ...]

On the fixed pairs ``ugm-eval-corr`` draws (seed 0) of ``split`` (default test, 96 pairs), the
second cloud of every pair is turned about the vertical through its centroid by each angle
(default 0 15 45 90 180 degrees) and matched again. Physics is the same under a turn about
gravity, so a descriptor of the cloth itself answers as well at every angle; one that reads where
a point lies in the centred frame does not. Errors are measured on the flat garment (as the
metric's), so they do not move with the turn. Printed: mean error (cm) of ours and geometric on
deform and object pairs per angle.
"""

import sys
from pathlib import Path

import numpy as np
import torch

from ugm.data import Shard
from ugm.data.pairs import DEFORM, OBJECT, PairConfig, PairDataset, turned_about_vertical
from ugm.learn.correspondence import _gather, feature_matches, geometric_matches
from ugm.learn.descriptor import Descriptor

ckpt, data = sys.argv[1], Path(sys.argv[2])
split = sys.argv[3] if len(sys.argv) > 3 else "test"
n_pairs = int(sys.argv[4]) if len(sys.argv) > 4 else 96
angles = [float(a) for a in sys.argv[5:]] or [0.0, 15.0, 45.0, 90.0, 180.0]
descriptor = Descriptor.load(ckpt)
pairs = PairConfig.from_dict(descriptor.hparams.get("pairs") or {})  # as ugm-eval-corr reads it
shards = [Shard.load(p) for p in sorted((data / split).glob("*.npz"))]
dataset = PairDataset(shards, pairs, length=n_pairs, seed=0, fixed=True)
items = [dataset[i] for i in range(len(dataset))]  # the same pairs at every angle
model = descriptor.model.eval()

print(f"{ckpt}: {n_pairs} {split} pairs; mean error (cm) on the flat garment")
print("| turn (degrees) | ours deform | geometric deform | ours object | geometric object |")
print("| ---: | ---: | ---: | ---: | ---: |")
for angle in angles:
    sums = {}  # (method, kind) -> [summed error m, queries]
    for start in range(0, len(items), 8):
        chunk = items[start : start + 8]
        batch = {k: torch.as_tensor(np.stack([item[k] for item in chunk])) for k in chunk[0]}
        batch["points_b"] = torch.as_tensor(
            np.stack([turned_about_vertical(item["points_b"], angle) for item in chunk])
        )  # (B, N, 3) turned
        with torch.no_grad():
            clouds = torch.cat([batch["points_a"], batch["points_b"]])  # (2B, N, 3)
            features_a, features_b = model(clouds).chunk(2)
        query, valid = batch["positive_a"], batch["positive_valid"]  # (B, P) each
        predicted = {
            "ours": feature_matches(features_a, features_b, query),
            "geometric": geometric_matches(batch["points_a"], batch["points_b"], query),
        }
        truth = _gather(batch["flat_b"], batch["positive_b"])  # (B, P, 3) m
        kind = batch["kind"][:, None].expand_as(valid)
        for name, guess in predicted.items():
            error = (_gather(batch["flat_b"], guess) - truth).norm(dim=-1)  # (B, P) m
            for label in (DEFORM, OBJECT):
                keep = valid & (kind == label)
                total = sums.setdefault((name, label), [0.0, 0])
                total[0] += float(error[keep].sum())
                total[1] += int(keep.sum())

    cm = {key: f"{100 * total / max(count, 1):.2f}" for key, (total, count) in sums.items()}
    columns = [cm[("ours", DEFORM)], cm[("geometric", DEFORM)]]
    columns += [cm[("ours", OBJECT)], cm[("geometric", OBJECT)]]
    print(f"| {angle:.0f} | " + " | ".join(columns) + " |")

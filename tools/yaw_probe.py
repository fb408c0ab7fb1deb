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
from torch.utils.data import default_collate

from ugm.data import Shard
from ugm.data.pairs import PairConfig, PairDataset, turned_about_vertical
from ugm.learn.correspondence import batch_errors, summarize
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
device = "cuda" if torch.cuda.is_available() else "cpu"  # the network on the GPU if there is one
model = descriptor.model.eval().to(device)

print(f"{ckpt}: {n_pairs} {split} pairs; mean error (cm) on the flat garment")
print("| turn (degrees) | ours deform | geometric deform | ours object | geometric object |")
print("| ---: | ---: | ---: | ---: | ---: |")
for angle in angles:
    found = {"ours": [], "geometric": []}  # method -> [(errors (Q,) m, kinds (Q,))]
    for start in range(0, len(items), 8):
        batch = default_collate(items[start : start + 8])
        batch["points_b"] = torch.as_tensor(
            np.stack([turned_about_vertical(p, angle) for p in batch["points_b"].numpy()])
        )  # (B, N, 3) turned
        with torch.no_grad():
            clouds = torch.cat([batch["points_a"], batch["points_b"]]).to(device)  # (2B, N, 3)
            features = tuple(f.cpu() for f in model(clouds).chunk(2))  # 2 x (B, N, 512)
        per_method, _ = batch_errors(batch, {"ours": features})  # the metric's own queries
        for name in found:
            found[name].append(per_method[name])
    means = {}
    for name, parts in found.items():
        errors, kinds = (torch.cat([p[i] for p in parts]).numpy() for i in (0, 1))
        means |= summarize(errors, kinds, prefix=f"{name}/", groups=("deform", "object"))
    columns = [
        f"{means[f'{m}/{k}/mean_error_cm']:.2f}"
        for k in ("deform", "object")
        for m in ("ours", "geometric")
    ]
    print(f"| {angle:.0f} | " + " | ".join(columns) + " |")

"""What kind of mistake a correspondence checkpoint makes on held-out pairs (issue 12).

    python tools/corr_error_anatomy.py MODEL.ckpt SELFPLAY_DIR [split] [pairs]

For the fixed pairs ``ugm-eval-corr`` draws (seed 0) of ``split`` (default test), every query
whose match lands farther than 5 cm from the truth on the flat garment is put in one class, by
the template coordinates of the predicted and the true place (x, y in [-1, 1], z the layer):
``layer``, the same place on the other layer (front for back); ``mirror``, the place mirrored
left for right (either layer); ``other``, anywhere else. Printed for ours and geometric, on
deform and object pairs: the share of queries in each class and the share of the summed error
they carry. Then, for deform pairs, the queries by how far their point moved between the two
states (table frame, cm): where the network leads geometry and where it does not.
``ours+mirror`` is the network matched on its features of each cloud and of the cloud mirrored
left to right, side by side (``ugm.models.MirrorEnsemble``, ``ugm-eval-corr mirror_ensemble=true``).
"""

import itertools
import sys
from pathlib import Path

import numpy as np
import torch

from ugm.data import Shard
from ugm.data.pairs import DEFORM, OBJECT, PairConfig, PairDataset
from ugm.learn.correspondence import _gather, feature_matches, geometric_matches
from ugm.learn.descriptor import Descriptor
from ugm.models import MirrorEnsemble

NEAR = 0.15  # template units (~4 cm on a tiny top): "the same place" in template x, y
WRONG = 0.05  # m on the flat garment: a mistake

ckpt, data = sys.argv[1], Path(sys.argv[2])
split = sys.argv[3] if len(sys.argv) > 3 else "test"
n_pairs = int(sys.argv[4]) if len(sys.argv) > 4 else 96
descriptor = Descriptor.load(ckpt)
pairs = PairConfig.from_dict(descriptor.hparams.get("pairs") or {})  # as ugm-eval-corr reads it
shards = [Shard.load(p) for p in sorted((data / split).glob("*.npz"))]
# fixed pairs (as every measurement's): never augmented, skeleton positives across garments
dataset = PairDataset(shards, pairs, length=n_pairs, seed=0, fixed=True)
model = descriptor.model.eval()
found = {"ours": [], "ours+mirror": [], "geometric": []}
moved = []  # (Q,) per batch: how far each valid query's point moved between the states, m
from_flat = []  # (Q,) per batch: the query's pair joins the flat state to a moved one
with torch.no_grad():
    for batch in torch.utils.data.DataLoader(dataset, batch_size=8):
        clouds = torch.cat([batch["points_a"], batch["points_b"]])  # (2B, N, 3)
        features_a, features_b = model(clouds).chunk(2)  # (B, N, D) each
        ensemble_a, ensemble_b = MirrorEnsemble(model)(clouds).chunk(2)  # (B, N, 2D) each
        query, valid = batch["positive_a"], batch["positive_valid"]  # (B, P) each
        predicted = {
            "ours": feature_matches(features_a, features_b, query),
            "ours+mirror": feature_matches(ensemble_a, ensemble_b, query),
            "geometric": geometric_matches(batch["points_a"], batch["points_b"], query),
        }
        truth_flat = _gather(batch["flat_b"], batch["positive_b"])  # (B, P, 3)
        truth_template = _gather(batch["template_b"], batch["positive_b"])  # (B, P, 3)
        kind = batch["kind"][:, None].expand_as(valid)
        here = _gather(batch["points_a"], query)  # (B, P, 3) the query point in state a
        there = _gather(batch["points_b"], batch["positive_b"])  # its true match in state b
        moved.append((there - here).norm(dim=-1)[valid])
        from_flat.append(batch["from_flat"][:, None].expand_as(valid)[valid])
        for name, guess in predicted.items():
            error = (_gather(batch["flat_b"], guess) - truth_flat).norm(dim=-1)  # (B, P) m
            template = _gather(batch["template_b"], guess)
            found[name].append((error[valid], truth_template[valid], template[valid], kind[valid]))

for name, parts in found.items():
    error, truth, guess, kind = (torch.cat([p[i] for p in parts]).numpy() for i in range(4))
    for label, title in ((DEFORM, "deform"), (OBJECT, "object")):
        keep = kind == label
        e, t, g = error[keep], truth[keep], guess[keep]
        wrong = e > WRONG
        other_layer = np.sign(g[:, 2]) * np.sign(t[:, 2]) < 0
        layer = wrong & other_layer & (np.linalg.norm(g[:, :2] - t[:, :2], axis=1) < NEAR)
        mirror = wrong & ~layer & (np.linalg.norm(g[:, :2] - t[:, :2] * [-1, 1], axis=1) < NEAR)
        other = wrong & ~layer & ~mirror
        total = e.sum()
        cells = "  ".join(
            f"{cls} {100 * m.mean():3.0f}% of queries, {100 * e[m].sum() / total:3.0f}% of error"
            for cls, m in (("layer", layer), ("mirror", mirror), ("other", other))
        )
        print(
            f"{name:11s} {title:6s} {keep.sum():4d} queries, mean {100 * e.mean():5.2f} cm, "
            f"> 5 cm {100 * wrong.mean():3.0f}%:  {cells}"
        )

moved, from_flat = torch.cat(moved).numpy(), torch.cat(from_flat).numpy()
BINS = (0.0, 0.02, 0.05, 0.10, 0.20, np.inf)  # m
print("deform queries by how far their point moved between the states: share, mean error (cm)")
for pairs_of, flat in (("from flat", True), ("moved -> moved", False)):
    for name, parts in found.items():
        error, kind = (torch.cat([p[i] for p in parts]).numpy() for i in (0, 3))
        keep = (kind == DEFORM) & (from_flat == flat)
        e, d = error[keep], moved[keep]
        cells = []
        for low, high in itertools.pairwise(BINS):
            m = (d >= low) & (d < high)
            if m.any():
                share, mean = 100 * m.mean(), 100 * e[m].mean()
                cells.append(f"{100 * low:.0f}-{100 * high:.0f}: {share:2.0f}% {mean:5.2f}")
        print(f"{pairs_of:14s} {name:11s} " + "  ".join(cells))

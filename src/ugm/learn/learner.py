"""``CorrespondenceLearner``: the backbone, its optimiser and metrics; the phase callbacks
(``ugm.learn.phases``) supply the loss terms."""

from __future__ import annotations

import functools
import math

import lightning as L
import numpy as np
import torch

from ugm.learn.correspondence import batch_errors, summarize
from ugm.learn.phases import Phase
from ugm.models import PointNet2

LR_SCHEDULES = ("constant", "cosine")


def lr_scale(
    step: int, *, schedule: str, warmup_steps: int, total_steps: int, floor: float
) -> float:
    """The learning rate at optimiser step ``step`` as a fraction of the peak: a linear warm-up
    over ``warmup_steps``, then ``constant`` (1) or ``cosine`` (half a cosine from 1 down to
    ``floor`` at ``total_steps``)."""
    warm = min(1.0, (step + 1) / warmup_steps) if warmup_steps > 0 else 1.0
    if schedule == "constant":
        return warm
    progress = min(max((step - warmup_steps) / max(total_steps - warmup_steps, 1), 0.0), 1.0)
    return warm * (floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * progress)))


class CorrespondenceLearner(L.LightningModule):
    """Learns 512-d per-point features whose cosine similarity finds corresponding points.

    Args:
        model: PointNet2 keyword arguments (``conf/model``).
        lr, weight_decay: Adam settings (``lr`` the peak learning rate).
        lr_schedule: ``constant`` (the paper's) or ``cosine`` (down to ``lr_floor x lr`` at the
            run's last step), after a linear warm-up over ``warmup_steps`` (see :func:`lr_scale`).
        temperature: InfoNCE temperature tau.
        category: the garment category.
        data: the self-play directory trained on.
        shards: the shard file names of each split this run used (that directory also holds
            the shards of other runs that shared it).
        pairs: the pair settings (``ugm.data.PairConfig`` as a dict).
        phases, ablation: the training phases and the ablation they make.

    Everything is kept in the checkpoint's hyper-parameters (plain data), so a checkpoint is
    self-describing for ``ugm-eval-corr`` and ``Descriptor.load``. Each validation appends the
    held-out errors of the network and of the baselines to ``learning_curve`` (a list of plain
    dicts, kept in the checkpoint so a resumed run draws its whole curve), and, where the data
    module measures training garments too (``val_train_pairs``), theirs under ``train/...``.
    """

    def __init__(
        self,
        *,
        model: dict | None = None,
        lr: float = 1e-3,
        weight_decay: float = 1e-5,
        lr_schedule: str = "constant",
        warmup_steps: int = 0,
        lr_floor: float = 0.1,
        temperature: float = 0.1,
        category: str = "tops",
        data: str | None = None,
        shards: dict[str, list[str]] | None = None,
        pairs: dict | None = None,
        phases: list[str] | None = None,
        ablation: str = "full",
    ) -> None:
        super().__init__()
        if lr_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"trainer.lr_schedule must be one of {LR_SCHEDULES}, got {lr_schedule!r}"
            )
        if warmup_steps < 0:
            raise ValueError(f"trainer.warmup_steps must be >= 0, got {warmup_steps!r}")
        if not 0.0 <= lr_floor <= 1.0:
            raise ValueError(f"trainer.lr_floor must be a fraction in [0, 1], got {lr_floor!r}")
        self.save_hyperparameters()
        self.model = PointNet2(**(model or {}))
        self.temperature = temperature
        self._val: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.learning_curve: list[dict[str, float]] = []

    def phases(self) -> list[Phase]:
        return [c for c in self.trainer.callbacks if isinstance(c, Phase)]

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """points (B, N, 3) m -> (B, N, D) unit features."""
        return self.model(points)

    def _features(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        clouds = torch.cat([batch["points_a"], batch["points_b"]])  # (2B, N, 3)
        return self.model(clouds).chunk(2)  # 2 x (B, N, D)

    def phase_terms(self, batch: dict) -> dict[str, torch.Tensor]:
        """Each active phase's loss term on ``batch`` (phases with nothing in it left out)."""
        features_a, features_b = self._features(batch)
        terms = {}
        for phase in self.phases():
            if not phase.active(self.global_step, self.trainer.max_steps):
                continue
            term = phase.loss(self, batch, features_a, features_b)
            if term is not None:
                terms[phase.name] = term
        return terms

    def training_step(self, batch: dict, batch_idx: int):
        return self.weighted_loss(self.phase_terms(batch))

    def weighted_loss(self, terms: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """The phases' weighted sum of ``terms`` (logged with each term), or None for no term:
        nothing in the batch for the active phases, and the step is skipped."""
        if not terms:
            return None
        weights = {phase.name: phase.weight for phase in self.phases()}
        total = sum(weights[name] * term for name, term in terms.items())
        for name, term in terms.items():
            self.log(f"train/loss_{name}", term)
        self.log("train/loss", total, prog_bar=True)
        self.log("train/lr", self.trainer.optimizers[0].param_groups[0]["lr"])
        return total

    def validation_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        splits = getattr(datamodule, "val_splits", None) or ["val"]
        errors_by_method, _ = batch_errors(batch, {"ours": self._features(batch)})
        for name, (errors, kinds) in errors_by_method.items():
            self._val.setdefault((splits[dataloader_idx], name), []).append(
                (errors.float().cpu().numpy(), kinds.cpu().numpy())
            )

    def on_validation_epoch_end(self) -> None:
        if not self._val:
            return
        point = {"step": int(self.global_step)}
        # not the deform parts: a split whose garments have one move each has none
        groups = ("deform", "object", "object_dense", "all")
        for (split, name), parts in sorted(self._val.items()):  # "ours" and the baselines
            errors, kinds = self._gathered(parts)
            # validation garments: "val/<method>/..."; training garments: "val_train/..."
            # (the curve's points: "<method>/..." and "train/<method>/...")
            logged, kept = ("val/", "") if split == "val" else ("val_train/", "train/")
            for key, value in summarize(errors, kinds, f"{name}/", groups).items():
                if not key.endswith("/queries"):
                    bar = logged + key == "val/ours/all/mean_error_cm"
                    # every rank holds every rank's errors: the same value, nothing to reduce
                    self.log(logged + key, value, prog_bar=bar, add_dataloader_idx=False,
                             rank_zero_only=True)  # fmt: skip
                    point[kept + key] = value
        self._val.clear()
        if not self.trainer.sanity_checking:
            self.learning_curve.append(point)

    def _gathered(self, parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
        """This rank's validation errors (Q,) and kinds (Q,), joined with every other rank's
        under DDP, so that each rank summarises all the pairs (a rank's share of a small set
        may lack a pair kind, and per-rank keys would then differ)."""
        errors = np.concatenate([e for e, _ in parts])
        kinds = np.concatenate([k for _, k in parts])
        if self.trainer.world_size > 1 and torch.distributed.is_initialized():
            everyone = [None] * self.trainer.world_size
            torch.distributed.all_gather_object(everyone, (errors, kinds))
            errors = np.concatenate([e for e, _ in everyone])
            kinds = np.concatenate([k for _, k in everyone])
        return errors, kinds

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["learning_curve"] = list(self.learning_curve)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.learning_curve = list(checkpoint.get("learning_curve", []))

    def configure_optimizers(self):
        h = self.hparams
        optimiser = torch.optim.Adam(self.parameters(), lr=h.lr, weight_decay=h.weight_decay)
        if h.lr_schedule == "constant" and h.warmup_steps == 0:
            return optimiser
        scale = functools.partial(
            lr_scale,
            schedule=h.lr_schedule,
            warmup_steps=h.warmup_steps,
            total_steps=self.trainer.max_steps,
            floor=h.lr_floor,
        )
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, scale)
        return {
            "optimizer": optimiser,
            "lr_scheduler": {"scheduler": scheduler, "interval": "step"},
        }

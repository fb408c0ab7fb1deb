"""The LightningDataModule: random training pairs from the train shards, fixed ones for val."""

from __future__ import annotations

import lightning as L
import torch

from ugm.data.pairs import PairConfig, PairDataset
from ugm.data.selfplay import SelfPlaySet


class SelfPlayDataModule(L.LightningDataModule):
    """Pairs from a self-play data set.

    The pair kinds drawn are those the training phases ask for: each phase callback adds its
    kind to ``pair_kinds`` in its ``setup`` (so leaving out cross-deformation leaves out its
    pairs too).

    Args:
        data: the self-play shards by split.
        pairs: pair settings.
        batch_size: pairs per batch.
        steps_per_epoch: training batches per epoch (pairs are drawn afresh each time).
        val_pairs: fixed validation pairs.
        num_workers: DataLoader worker processes.
        seed: seeds the validation pairs and the training draws.
    """

    def __init__(
        self,
        data: SelfPlaySet,
        pairs: PairConfig,
        *,
        batch_size: int = 32,
        steps_per_epoch: int = 100,
        val_pairs: int = 64,
        num_workers: int = 0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if batch_size < 1 or steps_per_epoch < 1 or val_pairs < 0 or num_workers < 0:
            raise ValueError(
                f"bad data module sizes: batch_size={batch_size}, steps_per_epoch="
                f"{steps_per_epoch}, val_pairs={val_pairs}, num_workers={num_workers}"
            )
        self.data, self.pairs = data, pairs
        self.batch_size, self.steps_per_epoch = batch_size, steps_per_epoch
        self.val_pairs, self.num_workers, self.seed = val_pairs, num_workers, seed
        self.pair_kinds: set[str] = set()
        self.shards: dict[str, list] = {}

    def setup(self, stage: str | None = None) -> None:
        for split in ("train", "val"):
            if split not in self.shards and self.data.splits.get(split):
                self.shards[split] = self.data.load(split)
        if "train" not in self.shards:
            raise ValueError(f"self-play data {self.data.directory} has no train shards")

    def _kinds(self) -> tuple[str, ...]:
        if not self.pair_kinds:
            raise ValueError(
                "no training phase asked for pairs: add CrossDeformation or CrossObject "
                "(conf/phase) to the trainer's callbacks"
            )
        return tuple(sorted(self.pair_kinds))

    def _loader(self, dataset: PairDataset, *, shuffle: bool) -> torch.utils.data.DataLoader:
        return torch.utils.data.DataLoader(
            dataset,
            batch_size=self.batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            drop_last=shuffle,
        )

    def train_dataloader(self):
        dataset = PairDataset(
            self.shards["train"],
            self.pairs,
            length=self.steps_per_epoch * self.batch_size,
            kinds=self._kinds(),
            seed=self.seed,
        )
        return self._loader(dataset, shuffle=True)

    def val_dataloader(self):
        shards = self.shards.get("val", [])
        if not shards or self.val_pairs == 0:
            return []
        kinds = tuple(k for k in ("deform", "object") if k != "object" or len(shards) >= 2)
        dataset = PairDataset(
            shards, self.pairs, length=self.val_pairs, kinds=kinds, seed=self.seed + 1, fixed=True
        )
        return self._loader(dataset, shuffle=False)

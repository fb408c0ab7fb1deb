"""The LightningDataModule: random training pairs from the train shards, fixed ones for val."""

from __future__ import annotations

import lightning as L
import torch

from ugm.data.pairs import PairConfig, PairDataset
from ugm.data.selfplay import SelfPlaySet

VAL_WORKERS = 4  # DataLoader workers of each validation set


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
        val_train_pairs: fixed pairs of the training garments measured beside them (0: none),
            so that the learning curve shows the gap between garments seen and new ones.
        num_workers: DataLoader worker processes.
        seed: seeds the validation pairs and the training draws.

    ``val_splits`` names the split of each validation dataloader, in order (``"val"``,
    ``"train"``), as :class:`ugm.learn.CorrespondenceLearner` reports them.
    """

    def __init__(
        self,
        data: SelfPlaySet,
        pairs: PairConfig,
        *,
        batch_size: int = 32,
        steps_per_epoch: int = 100,
        val_pairs: int = 64,
        val_train_pairs: int = 0,
        num_workers: int = 0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        sizes = (batch_size, steps_per_epoch, val_pairs, val_train_pairs, num_workers)
        if batch_size < 1 or steps_per_epoch < 1 or min(sizes[2:]) < 0:
            raise ValueError(
                f"bad data module sizes: batch_size={batch_size}, steps_per_epoch="
                f"{steps_per_epoch}, val_pairs={val_pairs}, val_train_pairs={val_train_pairs}, "
                f"num_workers={num_workers}"
            )
        self.data, self.pairs = data, pairs
        self.batch_size, self.steps_per_epoch = batch_size, steps_per_epoch
        self.val_pairs, self.val_train_pairs = val_pairs, val_train_pairs
        self.num_workers, self.seed = num_workers, seed
        self.val_splits: list[str] = []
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
        # the fixed validation sets are small: a few workers each, not the training's
        workers = self.num_workers if shuffle else min(self.num_workers, VAL_WORKERS)
        return torch.utils.data.DataLoader(
            dataset,
            batch_size=self.batch_size,
            shuffle=shuffle,
            num_workers=workers,
            persistent_workers=workers > 0,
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
        loaders, self.val_splits = [], []
        for split, count in (("val", self.val_pairs), ("train", self.val_train_pairs)):
            shards = self.shards.get(split, [])
            if not shards or count == 0:
                continue
            kinds = tuple(k for k in ("deform", "object") if k != "object" or len(shards) >= 2)
            dataset = PairDataset(
                shards, self.pairs, length=count, kinds=kinds, seed=self.seed + 1, fixed=True
            )
            loaders.append(self._loader(dataset, shuffle=False))
            self.val_splits.append(split)
        return loaders

"""The garment set of one category, split by seed into train, val and test, cached on disk.

Layout: ``<root>/<category>-<resolution>-gap<layer_gap>-v<format>/<seed>.npz`` plus
``set.json`` (``format``: the garment file format, so a new one makes a new set). Each split
draws its seeds from its own range (``SPLIT_SEEDS``: train from 0, val from 1,000,000, test
from 2,000,000), so the held-out garments stay the same when the training set grows. Files
are written atomically and existing ones are kept, so an interrupted run resumes where it
stopped.

A directory of garment files (``ugm-import ... --out DIR/``) can stand in for one split
(``data.garments.source=DIR``, ``data.garments.source_split=test``): e.g. train on procedural
garments, test on imported ones.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ugm._atomic import write_json
from ugm.garments import FORMAT_VERSION, Garment, make_garment

SPLITS = ("train", "val", "test")
# The first garment seed of each split; a split holds at most SPLIT_SIZE garments.
SPLIT_SIZE = 1_000_000
SPLIT_SEEDS = {split: i * SPLIT_SIZE for i, split in enumerate(SPLITS)}


@dataclass(frozen=True)
class GarmentSet:
    """Paths of a category's garments, by split; ``name`` names the set in the self-play
    cache (the directory's name, plus the source's and a digest of its files when a split
    comes from a garment directory)."""

    category: str
    directory: Path
    splits: dict[str, list[Path]]
    name: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", self.directory.name)

    def load(self, split: str) -> list[Garment]:
        return [Garment.load(path) for path in split_paths(self.splits, split)]


def split_paths(splits: dict[str, list[Path]], split: str) -> list[Path]:
    """The paths of ``split``; ValueError naming the valid splits for an unknown one."""
    if split not in splits:
        raise ValueError(f"unknown split {split!r}: valid are {list(splits)}")
    return splits[split]


def make_garment_set(
    category: str,
    counts: dict[str, int],
    *,
    root: str | os.PathLike,
    resolution: str | float = "default",
    layer_gap: float = 0.008,
    progress: bool = True,
) -> GarmentSet:
    """Makes (or finds) the garments of each split under ``root``.

    Args:
        category: garment category.
        counts: number of garments per split, keys from ``SPLITS``.
        root: cache directory; one sub-directory per garment configuration.
        resolution, layer_gap: as for ``make_garment``.
        progress: show a progress bar.
    """
    counts = dict(counts)
    if counts.pop("source", None) is not None:
        raise ValueError(
            "make_garment_set makes procedural garments: for data.garments.source "
            "use garment_set_from_config or with_source"
        )
    counts.pop("source_split", None)  # the config's data.garments, without a source
    unknown = set(counts) - set(SPLITS)
    if unknown:
        raise ValueError(f"unknown split(s) {sorted(unknown)}: valid are {list(SPLITS)}")
    for split, n in counts.items():
        if not isinstance(n, int) or not 0 <= n <= SPLIT_SIZE:
            raise ValueError(
                f"garment count for split {split!r} must be an int in [0, {SPLIT_SIZE}], got {n!r}"
            )
    directory = Path(root) / f"{category}-{resolution}-gap{layer_gap:g}-v{FORMAT_VERSION}"
    directory.mkdir(parents=True, exist_ok=True)
    seeds = {
        split: [SPLIT_SEEDS[split] + i for i in range(counts.get(split, 0))] for split in SPLITS
    }
    todo = [s for split in SPLITS for s in seeds[split] if not _path(directory, s).exists()]
    for seed in tqdm(todo, desc=f"garments {category}", unit="garment", disable=not progress):
        make_garment(category, seed=seed, resolution=resolution, layer_gap=layer_gap).save(
            _path(directory, seed)
        )
    write_json(directory / "set.json", {"category": category, "seeds": seeds})
    splits = {split: [_path(directory, s) for s in seeds[split]] for split in SPLITS}
    return GarmentSet(category, directory, splits)


def garment_set_from_config(
    cfg, *, counts: dict | None = None, progress: bool = True
) -> GarmentSet:
    """The garment set a Hydra config describes (``category``, ``data.garments`` or
    ``counts``, ``paths.data_dir``), made or found under ``<data_dir>/garments``; with
    ``data.garments.source`` set, split ``data.garments.source_split`` is that directory's
    garments (``with_source``)."""
    from omegaconf import OmegaConf

    counts = dict(counts or OmegaConf.to_container(cfg.data.garments, resolve=True))
    source, source_split = counts.pop("source", None), counts.pop("source_split", "test")
    source = cfg.data.garments.get("source") if source is None else source
    source_split = cfg.data.garments.get("source_split") or source_split
    procedural = make_garment_set(
        cfg.category.name,
        {k: v for k, v in counts.items() if not (source and k == source_split)},
        root=Path(cfg.paths.data_dir) / "garments",
        resolution=cfg.category.resolution,
        layer_gap=cfg.category.layer_gap,
        progress=progress,
    )
    return with_source(procedural, source, split=source_split) if source else procedural


def with_source(
    garment_set: GarmentSet, source: str | os.PathLike, *, split: str = "test"
) -> GarmentSet:
    """``garment_set`` with split ``split`` replaced by every garment file (``*.npz``, e.g.
    written by ``ugm-import``) in the directory ``source``, all of its category."""
    directory = Path(source)
    if not directory.is_dir():
        raise FileNotFoundError(f"garment source {str(directory)!r} is not a directory")
    if split not in SPLITS:
        raise ValueError(f"unknown source split {split!r}: valid are {list(SPLITS)}")
    paths = sorted(directory.glob("*.npz"))
    if not paths:
        raise ValueError(f"garment source {str(directory)!r} holds no garment (.npz) files")
    digest = hashlib.sha1()
    for path in paths:
        garment = Garment.load(path)  # ValueError naming a file that is no garment
        if garment.category != garment_set.category:
            raise ValueError(
                f"garment {str(path)!r} is {garment.category}, the set is {garment_set.category}"
            )
        digest.update(path.name.encode() + path.read_bytes())
    splits = {**garment_set.splits, split: paths}
    name = f"{garment_set.name}+{directory.name}-{digest.hexdigest()[:8]}"
    return GarmentSet(garment_set.category, garment_set.directory, splits, name)


def _path(directory: Path, seed: int) -> Path:
    return directory / f"{seed:06d}.npz"

"""``Descriptor``: a trained network for inference, loaded from a ``ugm-train`` checkpoint."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from ugm.models import MirrorEnsemble, PointNet2, match_features


class Descriptor:
    """Per-point features of observed clouds, and matching against them.

    Args:
        model: the trained backbone.
        category: the garment category it was trained on.
        device: torch device to run on.
        hparams: the checkpoint's hyper-parameters (data, pairs, phases, ablation, ...).
        mirror_ensemble: features are the network's of each cloud beside those of its mirror
            (:class:`ugm.models.MirrorEnsemble`, twice the length); ``model`` stays the network.
    """

    def __init__(
        self,
        model: PointNet2,
        *,
        category: str,
        device: str = "cpu",
        hparams: dict | None = None,
        mirror_ensemble: bool = False,
    ) -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.network = MirrorEnsemble(self.model) if mirror_ensemble else self.model
        self.category = category
        self.hparams = dict(hparams or {})

    @classmethod
    def load(
        cls, path: str | os.PathLike, *, device: str = "cpu", mirror_ensemble: bool = False
    ) -> Descriptor:
        """Reads a checkpoint written by ``ugm-train`` (plain data: ``weights_only=True``)."""
        ckpt = _read_checkpoint(path)
        hparams = ckpt["hyper_parameters"]
        # checkpoints written before the metric frame name no frame: they were trained in "unit"
        model = PointNet2(**{"frame": "unit", **(hparams.get("model") or {})})
        weights = {k.removeprefix("model."): v for k, v in ckpt["state_dict"].items()}
        model.load_state_dict(weights)
        return cls(
            model,
            category=hparams.get("category", "?"),
            device=device,
            hparams=hparams,
            mirror_ensemble=mirror_ensemble,
        )

    def shard_paths(
        self,
        split: str,
        selfplay_dir: str | os.PathLike | None = None,
        *,
        option: str = "selfplay_dir",
    ) -> list[Path]:
        """The self-play shards of ``split`` to measure this network on: every shard in
        ``selfplay_dir/<split>`` when a directory is given (e.g. imported garments' self-play);
        else those of the run that trained it (its data directory holds the shards of every
        run that shared it, e.g. with other garment counts). FileNotFoundError when none,
        naming ``option``, the setting that gives the directory."""
        data_dir = Path(selfplay_dir or self.hparams.get("data") or "")
        names = (self.hparams.get("shards") or {}).get(split) if selfplay_dir is None else None
        if names is None:  # a directory given, or a checkpoint that lists no shards
            paths = sorted((data_dir / split).glob("*.npz"))
        else:
            paths = [data_dir / split / name for name in names]
            missing = [str(p) for p in paths if not p.is_file()]
            if missing:
                raise FileNotFoundError(
                    f"{len(missing)} {split} shard(s) the checkpoint names are missing: "
                    f"{missing[:3]} (set {option}=<self-play dir>)"
                )
        if not paths:
            raise FileNotFoundError(
                f"no {split} shards at {data_dir / split} (set {option}=<self-play dir>)"
            )
        return paths

    @torch.no_grad()
    def features(self, points) -> np.ndarray:
        """points (N, 3) float32, m -> (N, D) float32 unit-length features."""
        points = torch.as_tensor(np.asarray(points, dtype=np.float32), device=self.device)
        if points.ndim != 2 or points.shape[-1] != 3:
            raise ValueError(f"points must be (N, 3), got {tuple(points.shape)}")
        return self.network(points[None])[0].float().cpu().numpy()

    @torch.no_grad()
    def match(self, query_features, points) -> tuple[np.ndarray, np.ndarray]:
        """The most similar point of ``points`` (N, 3) to each of ``query_features`` (Q, D):
        (Q,) int64 indices into ``points`` and (Q,) float32 cosine scores."""
        target = torch.as_tensor(self.features(points), device=self.device)
        query = torch.as_tensor(np.asarray(query_features, dtype=np.float32), device=self.device)
        index, score = match_features(query, target)
        return index.cpu().numpy().astype(np.int64), score.float().cpu().numpy()


def checkpoint_hparams(path: str | os.PathLike) -> dict:
    """The hyper-parameters of a ``ugm-train`` (or ``ugm-adapt``) checkpoint: its data,
    pairs, phases and ``ablation`` ("full", "w/o CD", ...), and ``adapted`` for an adapted one."""
    return dict(_read_checkpoint(path)["hyper_parameters"])


def _read_checkpoint(path: str | os.PathLike) -> dict:
    """A checkpoint's plain data (``weights_only=True``); FileNotFoundError or ValueError name it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if "hyper_parameters" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{str(path)!r} is not a ugm-train checkpoint")
    return ckpt

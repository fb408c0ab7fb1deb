"""Policies: how a stage's named points are found in an observation.

- ``oracle``: ground truth through traced vertex ids (an upper bound): for each point, the
  observed point whose traced vertex lies nearest, on the garment laid flat, to the point's
  ground-truth place, among points whose vertex the camera sees. Score: minus how much farther
  than one mesh edge that is (m): every point found to within an edge scores 0, the best there
  is, as a perfect descriptor would score every visible point alike.
- ``random``: uniformly random observed points, random scores.
- ``ours``: a learned descriptor (``ugm.learn.Descriptor``) and a demonstration: each demo
  point's feature is matched to its most similar observed point. Score: cosine similarity.
"""

from __future__ import annotations

import hashlib
import os
from typing import TYPE_CHECKING

import numpy as np

from ugm.tasks.task import Episodes, Stage, flat_xy

if TYPE_CHECKING:
    from ugm.sim import Observation
    from ugm.tasks.demos import DemoSet

__all__ = [
    "POLICIES",
    "OraclePolicy",
    "OursPolicy",
    "RandomPolicy",
    "ablation_label",
    "make_policy",
    "ours_variant_tag",
]

POLICIES = ("ours", "oracle", "random")


def ours_variant_tag(*, mirror_ensemble: bool, shots: int | None) -> str:
    """The suffix that names a variant of ``ours`` as a policy of its own, in its run
    directory and its ``ugm-report`` row: ``+mirror`` with the test-time mirror ensemble,
    ``+<n>shot`` for the default demo file of ``n`` > 1 demos (``shots``; None: a demo file
    of its own)."""
    tag = "+mirror" if mirror_ensemble else ""
    if shots is not None and shots > 1:
        tag += f"+{shots}shot"
    return tag


def ablation_label(*, policy: str, ckpt: str | os.PathLike | None, label: str | None) -> str:
    """The ablation an evaluation's results belong to (``ugm-report``'s ablation rows).

    For ``policy=ours`` the checkpoint says how it was trained (its ``ablation``: "full",
    "w/o CD", ...); ``label`` None takes that. A given label must agree with it: "w/o FA" marks
    an all-phase checkpoint that ``ugm-adapt`` did not adapt, any other label must be the
    checkpoint's own. Other policies are not ablated: "full" (ValueError for any other label).
    ``policy=ours`` without a checkpoint gets ``label`` or "full" (the policy itself says it
    needs one).
    """
    if policy != "ours":
        if label not in (None, "full"):
            raise ValueError(
                f"ablation_label={label!r} with policy={policy!r}: ablations are variants "
                "of policy=ours (leave ablation_label unset)"
            )
        return "full"
    if ckpt is None:
        return label or "full"
    from ugm.learn.descriptor import checkpoint_hparams

    hparams = checkpoint_hparams(ckpt)  # FileNotFoundError / ValueError name it
    trained = str(hparams.get("ablation", "full"))
    allowed = [trained] + (["w/o FA"] if trained == "full" and "adapted" not in hparams else [])
    if label is None:
        return trained
    if label not in allowed:
        how = "adapted by ugm-adapt" if "adapted" in hparams else f"trained {trained!r}"
        raise ValueError(
            f"ablation_label={label!r} does not fit checkpoint {str(ckpt)!r} ({how}): "
            f"it may be labelled {' or '.join(map(repr, allowed))}, or left unset ({trained!r})"
        )
    return label


class OraclePolicy:
    """Ground-truth keypoints through the camera's traced vertex ids."""

    name = "oracle"

    def select(
        self, episodes: Episodes, world: int, stage_index: int, stage: Stage, obs: Observation
    ) -> tuple[np.ndarray, np.ndarray]:
        garment = episodes.garments[world]
        seen = np.flatnonzero(obs.visible[obs.vertex_ids])
        candidates = seen if len(seen) else np.arange(len(obs.points))
        flat = garment.vertices[obs.vertex_ids[candidates], :2].astype(np.float64)  # (C, 2)
        targets = np.stack([flat_xy(ref, garment) for ref in stage.points.values()])  # (P, 2)
        d = np.linalg.norm(targets[:, None] - flat[None], axis=-1)  # (P, C)
        best = np.argmin(d, axis=1)
        error = d[np.arange(len(targets)), best]
        return candidates[best], -np.maximum(error - garment.edge_length, 0.0).astype(np.float32)


class RandomPolicy:
    """Random observed points; each episode and stage draws from its own seed."""

    name = "random"

    def __init__(self, *, seed: int = 0) -> None:
        self.seed = int(seed)
        self._calls: dict[tuple[int, int], int] = {}

    def select(
        self, episodes: Episodes, world: int, stage_index: int, stage: Stage, obs: Observation
    ) -> tuple[np.ndarray, np.ndarray]:
        key = (episodes.seeds[world], stage_index)
        self._calls[key] = self._calls.get(key, -1) + 1
        rng = np.random.default_rng([self.seed, *key, self._calls[key]])
        P = len(stage.points)
        return rng.integers(len(obs.points), size=P), rng.random(P).astype(np.float32)


class OursPolicy:
    """A learned descriptor matched against demonstrations.

    Args:
        ckpt: a checkpoint written by ``ugm-train``.
        demos: the demonstrations of the task (one or a few-shot set); each stage's query
            feature per point is the normalised mean of the demos' features at that point.
        device: torch device of the descriptor; ``"auto"``: the first GPU if there is one.
        mirror_ensemble: match on the features of each cloud beside those of its mirror
            (:class:`ugm.models.MirrorEnsemble`; twice the network's time).
    """

    name = "ours"

    def __init__(
        self, ckpt, demos: DemoSet, *, device: str = "cpu", mirror_ensemble: bool = False
    ) -> None:
        import torch

        from ugm.learn import Descriptor

        if device == "auto":
            device = "cuda" if torch.cuda.is_available() else "cpu"

        self.descriptor = Descriptor.load(ckpt, device=device, mirror_ensemble=mirror_ensemble)
        self.demos = demos
        self._queries: dict[int, np.ndarray] = {}
        self._demo_features: dict[tuple[int, int], np.ndarray] = {}
        self._cloud: tuple[bytes, np.ndarray] | None = None  # the last cloud's features

    def query(self, stage_index: int, stage: Stage) -> np.ndarray:
        """(P, D) unit query features of the stage's points, from the demonstrations."""
        if stage_index not in self._queries:
            feats = []
            for demo in self.demos.demos:
                recorded = demo.stages[stage_index]
                if recorded.point_names != stage.point_names:
                    raise ValueError(
                        f"demo stage {stage_index} has points {list(recorded.point_names)}, the "
                        f"task's stage {stage.name!r} has {list(stage.point_names)}: record the "
                        "demo again (ugm-demo)"
                    )
                f = self.demo_features(self.demos.demos.index(demo), stage_index)  # (N, D)
                feats.append(f[recorded.indices])  # (P, D)
            mean = np.mean(feats, axis=0)
            self._queries[stage_index] = mean / np.linalg.norm(mean, axis=1, keepdims=True)
        return self._queries[stage_index]

    def demo_features(self, demo: int, stage_index: int) -> np.ndarray:
        """(N, D) float32 features of demo ``demo``'s observation at stage ``stage_index``
        (computed once)."""
        key = (demo, stage_index)
        if key not in self._demo_features:
            points = self.demos.demos[demo].stages[stage_index].points
            self._demo_features[key] = self.descriptor.features(points)
        return self._demo_features[key]

    def cloud_features(self, points: np.ndarray) -> np.ndarray:
        """(N, D) float32 descriptor features of ``points`` (N, 3) m; the last cloud's are
        kept, so the stages chosen on one cloud run the network once."""
        points = np.ascontiguousarray(points, dtype=np.float32)
        key = hashlib.sha1(points).digest() + str(points.shape).encode()
        if self._cloud is None or self._cloud[0] != key:
            self._cloud = (key, self.descriptor.features(points))
        return self._cloud[1]

    def choose(
        self, stage_index: int, stage: Stage, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each of the stage's points matched in a cloud: ``points`` (N, 3) float32, m, in the
        table frame (z up, the table at z = 0) -> (P,) int64 indices into ``points`` and (P,)
        float32 cosine scores. What ``ugm-evaluate`` and ``ugm-act`` both choose with."""
        import torch

        from ugm.models import match_features

        device = self.descriptor.device
        query = torch.as_tensor(
            np.asarray(self.query(stage_index, stage), np.float32), device=device
        )
        target = torch.as_tensor(self.cloud_features(points), device=device)
        index, score = match_features(query, target)
        return index.cpu().numpy().astype(np.int64), score.float().cpu().numpy()

    def select(
        self, episodes: Episodes, world: int, stage_index: int, stage: Stage, obs: Observation
    ) -> tuple[np.ndarray, np.ndarray]:
        return self.choose(stage_index, stage, obs.points)


def make_policy(
    name: str,
    *,
    seed: int = 0,
    ckpt=None,
    demos: DemoSet | None = None,
    device: str = "cpu",
    mirror_ensemble: bool = False,
):
    """The policy called ``name`` (one of :data:`POLICIES`); ``mirror_ensemble`` is ``ours``'s
    (:class:`OursPolicy`).

    Raises:
        ValueError: an unknown name, ``ours`` without a checkpoint or demonstrations, or
            ``mirror_ensemble`` for a policy without a descriptor.
    """
    if mirror_ensemble and name != "ours":
        raise ValueError(
            f"mirror_ensemble=true is a setting of policy=ours (a learned descriptor), not of "
            f"policy={name}"
        )
    if name == "oracle":
        return OraclePolicy()
    if name == "random":
        return RandomPolicy(seed=seed)
    if name == "ours":
        if ckpt is None:
            raise ValueError("policy=ours needs ckpt=PATH, a checkpoint written by ugm-train")
        if demos is None:
            raise ValueError("policy=ours needs demonstrations (ugm-demo records them)")
        return OursPolicy(ckpt, demos, device=device, mirror_ensemble=mirror_ensemble)
    raise ValueError(f"unknown policy {name!r}: valid are {list(POLICIES)}")

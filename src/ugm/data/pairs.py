"""Training pairs: two observed clouds and which of their points correspond.

Cross-deformation (``DEFORM``): one garment in two states. A point's true match is the point of
the other cloud at the same place on the flat garment (barycentric coordinates make that
exact): a positive is kept where the other cloud has a point within ``match_tolerance`` of it
on the flat garment and the point's traced vertex is visible in the other view.

Cross-object (``OBJECT``): two garments of a category, each in some state. Positives are the
skeleton points: skeleton vertex i of one garment matches skeleton vertex i of the other; each
is taken to the current state by vertex identity (of the observed points traced to the vertex,
the one nearest to it on the flat garment) and kept where it is visible in both views. With
``object_positives="dense"`` training pairs take any point of one cloud instead whose template
place (the category's shared frame) the other cloud shows: its match is the point nearest in
template coordinates, within ``DENSE_TEMPLATE_TOLERANCE``; validation and test pairs keep the
skeleton, so that their ``object`` error means the same in every run.

Negatives: ``negatives`` points per positive, uniform over the points of the other cloud that
lie farther than ``negative_radius`` from the positive on the flat garment (so a negative is
never the positive itself, nor a point a few millimetres from it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree

from ugm.data.shards import Shard
from ugm.models import mirrored_left_right

DEFORM, OBJECT = 0, 1
# template units (~1 cm on a top): a place counts as seen in a cloud with a point this close to
# it in template coordinates (dense cross-object positives, and the dense metric's queries)
DENSE_TEMPLATE_TOLERANCE = 0.03
OBJECT_POSITIVES = ("skeleton", "dense")
_REJECTION_ROUNDS = 6  # far_negatives' rounds of redrawing before the exact fallback
PAIR_KINDS = {"deform": DEFORM, "object": OBJECT}


@dataclass(frozen=True)
class PairConfig:
    """How pairs are drawn (``conf/data/selfplay.yaml``, ``pairs``).

    Attributes:
        points: points per cloud, drawn from the stored ones without replacement.
        train_points: points per cloud of the training pairs alone (None: ``points``);
            validation and test pairs keep ``points``. The authors' code trained on 5,000 of
            the 10,000 observed points. Fewer points make a step cheaper (the network's
            forward and backward 1.8x faster at 5,000 than at 10,000 on the CPU, the CPU
            profile's epoch 1.34x at 1,024 against 2,048) while the network is still measured
            on the clouds it will be given (docs/benchmarks.md). Off by default.
        positives: correspondences per pair (drawn with replacement if fewer exist).
        negatives: negatives per positive.
        object_fraction: share of cross-object pairs.
        match_tolerance: how close on the flat garment a point's true match lies, m; must stay
            under the layer gap so a front point never matches the back.
        negative_radius: negatives lie farther than this from their positive on the flat
            garment, m.
        yaw_augment: training clouds are each turned about the vertical through their
            centroid by an angle uniform in +-this, degrees (0: off). Physics is the same under
            a turn about gravity, so a turned state is one the simulator could have made
            (the camera looks straight down; only its perspective differs slightly).
            Validation and test pairs are never turned.
        scale_augment: training clouds are scaled about their centroid by a factor uniform in
            ``[1 - this, 1 + this]`` (0: off): one factor for both clouds of a cross-deformation
            pair (the same garment, made larger or smaller), one per cloud of a cross-object
            pair (garments of more different sizes than the set holds). The states stay the
            simulator's; only their size changes, so this widens the sizes the network sees,
            not the shapes. Validation and test pairs are never scaled.
        stretch_augment: training clouds are stretched along each horizontal axis of the table
            by its own factor uniform in ``[1 - this, 1 + this]`` (0: off; after
            ``scale_augment``), drawn like it: once for both clouds of a cross-deformation pair,
            once per cloud of a cross-object pair. Where ``scale_augment`` widens the sizes,
            this widens the proportions (a wider body, longer sleeves) that the procedural set
            holds. Validation and test pairs are never stretched. Measured worse on the CPU
            profile (docs/benchmarks.md, issue 12); off by default.
        mirror_augment: each training pair is mirrored left to right with probability 1/2
            (both clouds together, each across the vertical plane through its centroid normal
            to the table's x axis, the garments' left-right axis as they lie flat). Physics is
            the same in a mirror and the garments are left-right symmetric up to their mesh, so
            a mirrored state is one the mirrored moves would have made; positives are index
            pairs and hold unchanged. It doubles the distinct deformations seen in training.
            Validation and test pairs are never mirrored. Measured on one GPU lease's data
            (docs/benchmarks.md, issue 12): held-out deformation error 12% lower on that lease's
            test pairs, 4% on another lease's; on by default.
        object_positives: what corresponds across garments in training pairs: ``"skeleton"``
            (the paper's: the category's skeleton places) or ``"dense"`` (any point whose
            template place the other cloud shows, :func:`dense_object_matches`). Validation
            and test pairs always use the skeleton. Measured (docs/benchmarks.md, issue 12):
            lower dense cross-garment error, level on held-out deformation pairs.
    """

    points: int = 10000
    train_points: int | None = None
    positives: int = 20
    negatives: int = 150
    object_fraction: float = 0.5
    match_tolerance: float = 0.005
    negative_radius: float = 0.03
    yaw_augment: float = 0.0
    scale_augment: float = 0.0
    stretch_augment: float = 0.0
    mirror_augment: bool = True
    object_positives: str = "skeleton"

    def __post_init__(self) -> None:
        for name in ("points", "positives", "negatives"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"pairs.{name} must be an int >= 1, got {value!r}")
        if self.train_points is not None and (
            not isinstance(self.train_points, int) or self.train_points < 1
        ):
            raise ValueError(
                f"pairs.train_points must be an int >= 1 or null, got {self.train_points!r}"
            )
        if not 0.0 <= self.object_fraction <= 1.0:
            raise ValueError(f"pairs.object_fraction must be in [0, 1], got {self.object_fraction}")
        if not self.match_tolerance > 0:
            raise ValueError(f"pairs.match_tolerance must be > 0, got {self.match_tolerance}")
        if not self.negative_radius >= 0:
            raise ValueError(f"pairs.negative_radius must be >= 0, got {self.negative_radius}")
        if not 0.0 <= self.yaw_augment <= 180.0:
            raise ValueError(
                f"pairs.yaw_augment must be in [0, 180] degrees, got {self.yaw_augment}"
            )
        for name in ("scale_augment", "stretch_augment"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"pairs.{name} must be in [0, 1), got {value}")
        if not isinstance(self.mirror_augment, bool):
            raise ValueError(
                f"pairs.mirror_augment must be true or false, got {self.mirror_augment!r}"
            )
        if self.object_positives not in OBJECT_POSITIVES:
            raise ValueError(
                f"pairs.object_positives must be one of {OBJECT_POSITIVES}, "
                f"got {self.object_positives!r}"
            )

    @classmethod
    def from_dict(cls, values: dict) -> PairConfig:
        unknown = sorted(set(values) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(
                f"unknown pairs setting(s) {unknown}: valid are {sorted(cls.__dataclass_fields__)}"
            )
        return cls(**values)


@dataclass
class View:
    """One garment state's cloud, subsampled: (N, 3) observed and flat points, their template
    coordinates, traced ids."""

    shard: Shard
    state: int
    index: np.ndarray  # (N,) which stored points of the state
    points: np.ndarray  # (N, 3) float32, m
    flat: np.ndarray  # (N, 3) float32, m: the same places on the flat garment
    template: np.ndarray  # (N, 3) float32: the same places in the category's template frame
    vertex_ids: np.ndarray  # (N,) traced vertices
    visible: np.ndarray  # (V,) bool


def view(shard: Shard, state: int, n_points: int, rng: np.random.Generator) -> View:
    """State ``state`` of ``shard`` with ``n_points`` of its stored points (fewer stored: all of
    them, drawn with replacement up to ``n_points``)."""
    stored = shard.points.shape[1]
    index = rng.choice(stored, size=n_points, replace=stored < n_points)
    return View(
        shard,
        state,
        index,
        shard.points[state, index],
        shard.flat_points(state, index),
        shard.interpolate(shard.garment.template, state, index),
        shard.vertex_ids[state, index],
        shard.visible[state],
    )


def turned_about_vertical(points: np.ndarray, degrees: float) -> np.ndarray:
    """(N, 3) points turned by ``degrees`` about the vertical axis through their centroid."""
    angle = np.deg2rad(degrees)
    cos, sin = np.cos(angle), np.sin(angle)
    rotation = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]], dtype=points.dtype)
    centroid = points.mean(axis=0)
    return (points - centroid) @ rotation.T + centroid


def scaled_about_centroid(points: np.ndarray, factor: float | np.ndarray) -> np.ndarray:
    """(N, 3) points scaled about their centroid by ``factor``: one number, or (3,) one per
    axis."""
    centroid = points.mean(axis=0)
    return ((points - centroid) * factor + centroid).astype(points.dtype)


def deformation_matches(a: View, b: View, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of the points of ``a`` with a true match in ``b``: on the same garment,
    within ``tolerance`` on the flat garment, and traced to a vertex visible in ``b``."""
    if a.shard.garment is not b.shard.garment and a.shard is not b.shard:
        raise ValueError("deformation_matches needs two views of one garment")
    distance, ib = cKDTree(b.flat).query(a.flat, distance_upper_bound=tolerance)
    ia = np.flatnonzero(np.isfinite(distance) & b.visible[a.vertex_ids])
    return ia, ib[ia]


def traced_points(v: View, vertices: np.ndarray) -> np.ndarray:
    """(K,) index of the observed point at each of ``vertices`` (K,), by vertex identity: of the
    points traced to the vertex, the one nearest to it on the flat garment; -1 where the vertex
    is hidden, no point traces to it, or the vertex id is -1 (a skeleton place the garment
    lacks)."""
    rest = v.shard.garment.vertices
    found = np.full(len(vertices), -1, dtype=np.int64)
    for k, vertex in enumerate(vertices):
        if vertex < 0:
            continue
        traced = np.flatnonzero(v.vertex_ids == vertex)
        if len(traced) and v.visible[vertex]:
            found[k] = traced[np.argmin(np.linalg.norm(v.flat[traced] - rest[vertex], axis=1))]
    return found


def object_matches(a: View, b: View) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of the skeleton points seen in both views (same category)."""
    if len(a.shard.garment.skeleton) != len(b.shard.garment.skeleton):
        raise ValueError("object_matches needs two garments of one category (same skeleton)")
    sa = traced_points(a, a.shard.garment.skeleton)
    sb = traced_points(b, b.shard.garment.skeleton)
    both = (sa >= 0) & (sb >= 0)
    return sa[both], sb[both]


def dense_object_matches(a: View, b: View) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of the points of ``a`` whose template place ``b`` shows: for each point
    of a, the point of b nearest in template coordinates, kept where it lies within
    ``DENSE_TEMPLATE_TOLERANCE`` (the template's third coordinate is the layer, +-1, so a match
    never crosses to the other layer)."""
    distance, ib = cKDTree(b.template).query(
        a.template, distance_upper_bound=DENSE_TEMPLATE_TOLERANCE
    )
    ia = np.flatnonzero(np.isfinite(distance))
    return ia, ib[ia]


def far_negatives(
    flat_b: np.ndarray, positive_b: np.ndarray, count: int, radius: float, rng: np.random.Generator
) -> np.ndarray:
    """(P, count) indices into cloud b, for each positive uniform over the points of b farther
    than ``radius`` (m) from it on the flat garment; ``flat_b`` (N, 3), ``positive_b`` (P,).
    Where no point is that far (a tiny cloud), uniform over all points but the positive.

    Drawn by rejection (uniform draws, the ones too close drawn again), which is uniform over
    the allowed points and costs P x count distances, not P x N; rows still holding a close
    draw after a few rounds (nearly every point close) are finished exactly."""
    N = len(flat_b)
    centre = flat_b[positive_b][:, None]  # (P, 1, 3)
    out = rng.integers(N, size=(len(positive_b), count))  # (P, count)
    for _ in range(_REJECTION_ROUNDS):
        close = np.linalg.norm(flat_b[out] - centre, axis=-1) <= radius  # (P, count)
        if not close.any():
            return out
        out[close] = rng.integers(N, size=int(close.sum()))
    close = np.linalg.norm(flat_b[out] - centre, axis=-1) <= radius
    for p in np.flatnonzero(close.any(axis=1)):
        distance = np.linalg.norm(flat_b - centre[p], axis=-1)  # (N,)
        allowed = np.flatnonzero(distance > radius)
        if not len(allowed):
            allowed = np.flatnonzero(np.arange(N) != positive_b[p])
        out[p, close[p]] = allowed[rng.integers(len(allowed), size=int(close[p].sum()))]
    return out


def make_pair(
    a: View,
    b: View,
    kind: int,
    config: PairConfig,
    rng: np.random.Generator,
    *,
    dense: bool = False,
) -> dict:
    """One pair as arrays: the two clouds, their flat points and template coordinates,
    ``positives`` index pairs (``positive_valid`` False where the pair has none at all),
    ``negatives`` per positive. ``dense``: a cross-object pair's positives are
    :func:`dense_object_matches`, not the skeleton's."""
    if kind == DEFORM:
        ia, ib = deformation_matches(a, b, config.match_tolerance)
    elif dense:
        ia, ib = dense_object_matches(a, b)
    else:
        ia, ib = object_matches(a, b)
    P, M = config.positives, config.negatives
    if len(ia):
        pick = rng.choice(len(ia), size=P, replace=len(ia) < P)
        pos_a, pos_b, valid = ia[pick], ib[pick], np.ones(P, dtype=bool)
    else:
        pos_a = pos_b = np.zeros(P, dtype=np.int64)
        valid = np.zeros(P, dtype=bool)
    return {
        "points_a": a.points,  # (N, 3)
        "points_b": b.points,  # (N, 3)
        "flat_a": a.flat,  # (N, 3)
        "flat_b": b.flat,  # (N, 3)
        "template_a": a.template,  # (N, 3)
        "template_b": b.template,  # (N, 3)
        "positive_a": pos_a.astype(np.int64),  # (P,)
        "positive_b": pos_b.astype(np.int64),  # (P,)
        "positive_valid": valid,  # (P,)
        "negative_b": far_negatives(b.flat, pos_b, M, config.negative_radius, rng),  # (P, M)
        "kind": np.int64(kind),
        "same_garment": np.bool_(a.shard is b.shard),
        "from_flat": np.bool_(min(a.state, b.state) == 0),  # one cloud is the flat state
    }


class PairDataset(torch.utils.data.Dataset):
    """Random pairs from the shards of one split; item ``i`` is a fresh random pair.

    Args:
        shards: the split's shards (at least two for cross-object pairs).
        config: pair settings.
        length: items per epoch.
        kinds: which pair kinds to draw (``"deform"``, ``"object"``); the mix follows
            ``config.object_fraction`` when both are present.
        seed: with ``fixed=True`` item ``i`` is always the same pair (validation); otherwise
            every item drawn is a new pair: each draw advances a per-process counter, and the
            process's torch seed (distinct per DataLoader worker and rank) salts it, so pairs
            differ across epochs, persistent workers and ranks.
    """

    def __init__(
        self,
        shards: list[Shard],
        config: PairConfig,
        *,
        length: int,
        kinds: tuple[str, ...] = ("deform", "object"),
        seed: int = 0,
        fixed: bool = False,
    ) -> None:
        if not shards:
            raise ValueError("PairDataset needs at least one shard")
        unknown = set(kinds) - set(PAIR_KINDS)
        if unknown or not kinds:
            raise ValueError(f"pair kinds {list(kinds)}: choose from {list(PAIR_KINDS)}")
        if "object" in kinds and len(shards) < 2:
            raise ValueError("cross-object pairs need at least two garments")
        if "deform" in kinds and max(s.num_states for s in shards) < 2:
            raise ValueError("cross-deformation pairs need garments with at least two states")
        self.shards, self.config, self.length = shards, config, length
        self.kinds, self.seed, self.fixed = tuple(kinds), seed, fixed
        self._draws = 0  # items drawn by this process's copy of the dataset

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, i: int) -> dict:
        if self.fixed:
            rng = np.random.default_rng([self.seed, i])
        else:
            self._draws += 1  # never repeats within a process, whatever the epoch
            rng = np.random.default_rng([self.seed, i, torch.initial_seed() % 2**32, self._draws])
        kind = self._kind(rng)
        if kind == DEFORM:
            candidates = [k for k, s in enumerate(self.shards) if s.num_states >= 2]
            j_shard = candidates[rng.integers(len(candidates))]
            a = b = self.shards[j_shard]
            i_a, i_b = rng.choice(a.num_states, size=2, replace=False)
        else:
            i_shard, j_shard = rng.choice(len(self.shards), size=2, replace=False)
            a, b = self.shards[i_shard], self.shards[j_shard]
            i_a, i_b = rng.integers(a.num_states), rng.integers(b.num_states)
        n = self.config.points if self.fixed else self.config.train_points or self.config.points
        dense = self.config.object_positives == "dense" and not self.fixed
        pair = make_pair(
            view(a, i_a, n, rng), view(b, i_b, n, rng), kind, self.config, rng, dense=dense
        )
        pair["garment_b"] = np.int64(j_shard)  # which of the shards cloud b is (for intervals)
        if self.config.yaw_augment > 0 and not self.fixed:
            for key in ("points_a", "points_b"):
                angle = rng.uniform(-self.config.yaw_augment, self.config.yaw_augment)
                pair[key] = turned_about_vertical(pair[key], angle)
        s, t = self.config.scale_augment, self.config.stretch_augment
        if (s > 0 or t > 0) and not self.fixed:
            clouds = 2 if kind == OBJECT else 1  # a factor per garment: one for a deform pair
            factors = np.ones((clouds, 3))  # (clouds, 3) per axis x, y, z
            if s > 0:
                factors *= rng.uniform(1 - s, 1 + s, size=(clouds, 1))
            if t > 0:
                factors[:, :2] *= rng.uniform(1 - t, 1 + t, size=(clouds, 2))
            for key, f in zip(
                ("points_a", "points_b"), np.broadcast_to(factors, (2, 3)), strict=True
            ):
                pair[key] = scaled_about_centroid(pair[key], f)
        if self.config.mirror_augment and not self.fixed and rng.random() < 0.5:
            for key in ("points_a", "points_b"):
                pair[key] = mirrored_left_right(pair[key])
        return pair

    def _kind(self, rng: np.random.Generator) -> int:
        if len(self.kinds) == 1:
            return PAIR_KINDS[self.kinds[0]]
        return OBJECT if rng.random() < self.config.object_fraction else DEFORM

"""``make_garment``: sample a shape, draw its pattern, mesh it, annotate it."""

from __future__ import annotations

import functools

import numpy as np
import shapely

from ugm.garments._src.garment import Garment
from ugm.garments._src.mesh import harmonic_template, mesh_outline
from ugm.garments._src.outline import BACK, FRONT, Outline
from ugm.garments._src.patterns import PART_NAMES, build_outline, keypoint_specs, part_labels
from ugm.garments._src.shapes import PARAMS, REFERENCE, failed_rules

CATEGORIES = tuple(PARAMS)
RESOLUTIONS = {"default": 3000, "tiny": 400}  # target vertex counts
EDGE_LENGTH_RANGE = (0.005, 0.2)  # metres, for an explicit resolution
DEFAULT_EDGE_LIMITS = (0.014, 0.028)  # "default" keeps its edge length within these
DEFAULT_LAYER_GAP = 0.008  # metres: two particle radii of 4 mm
SKELETON_PER_LAYER = 24
MIN_CORNER_DEG = 30.0
MAX_TURN_DEG = 30.0  # between two points of a curve's dense polyline
_SAMPLE_TRIES = 200
_VERTS_PER_AREA = 2 / np.sqrt(3)  # vertices per m^2 of an equilateral mesh of unit edge


def make_garment(
    category: str,
    *,
    seed: int,
    resolution: str | float = "default",
    layer_gap: float = DEFAULT_LAYER_GAP,
    **shape: float,
) -> Garment:
    """Makes one procedural garment, laid flat on the table.

    Args:
        category: ``"tops"``, ``"dress"`` or ``"trousers"``.
        seed: seeds the shape sampling; the same seed and arguments give the same garment.
        resolution: ``"default"`` (about 3,000 vertices, edge 1.4-2.8 cm), ``"tiny"`` (at most
            500 vertices, for tests), or the edge length in metres.
        layer_gap: distance between the front and back layers in the flat state, metres.
        **shape: shape parameters to fix (metres; radians for angles); the rest are sampled.
            ``shape_params(category)`` lists them with their valid ranges.

    Returns:
        The garment, centred on the origin in x and y.

    Raises:
        ValueError: unknown category, unknown or out-of-range shape value, a shape whose fixed
            values break a rule, or a bad resolution.
    """
    params = _params(category)
    if not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an int, got {seed!r}")
    if not (np.isfinite(layer_gap) and 0.0 < layer_gap < 0.05):
        raise ValueError(f"layer_gap must be in (0, 0.05) m, got {layer_gap!r}")
    unknown = sorted(set(shape) - set(params))
    if unknown:
        raise ValueError(
            f"unknown {category} shape parameter(s) {unknown}: valid are {sorted(params)}"
        )
    fixed = {name: params[name].check(value, category) for name, value in shape.items()}
    rng = np.random.default_rng([int(seed), CATEGORIES.index(category)])
    sampled = _sample_shape(category, fixed, rng)
    return _build(category, int(seed), sampled, resolution, layer_gap, _canonical(category))


def shape_params(category: str):
    """The shape parameters of a category, name to ``ShapeParam`` (ranges and meaning)."""
    return dict(_params(category))


def _params(category: str):
    if category not in PARAMS:
        raise ValueError(f"unknown garment category {category!r}: valid are {list(CATEGORIES)}")
    return PARAMS[category]


def _sample_shape(category: str, fixed: dict[str, float], rng: np.random.Generator):
    problem = ""
    for _ in range(_SAMPLE_TRIES):
        shape = {name: fixed.get(name, p.sample(rng)) for name, p in PARAMS[category].items()}
        problems = failed_rules(category, shape)
        if not problems:
            problems = _geometry_problems(build_outline(category, shape))
        if not problems:
            return shape
        problem = problems[0]
        if set(fixed) == set(PARAMS[category]):
            break
    raise ValueError(f"{category} shape {fixed} is not a valid garment: {problem}")


def _geometry_problems(outline: Outline) -> list[str]:
    """What makes an outline unfit to sew: a self-crossing silhouette, a kink inside a curve, or
    a convex corner sharper than MIN_CORNER_DEG. (A narrow notch, such as the crotch of long
    trousers, is fine: the gap lies outside the cloth.)"""
    for lay in (FRONT, BACK):
        if not shapely.Polygon(outline.polygon(lay)).is_valid:
            return ["the outline crosses itself (e.g. a sleeve over the body)"]
        names = outline.loops[lay]
        for name, nxt in zip(names, [*names[1:], names[0]], strict=True):
            turns = _turns_deg(outline.curves[name].points)
            if len(turns) and turns.max() > MAX_TURN_DEG:
                return [f"curve {name!r} has a kink of {turns.max():.0f} degrees"]
            corner = outline.curves[nxt].points[0]
            back = outline.curves[name].points[-2] - corner
            ahead = outline.curves[nxt].points[1] - corner
            cross = ahead[0] * back[1] - ahead[1] * back[0]
            inner = np.degrees(np.arctan2(cross, ahead @ back)) % 360.0  # ccw, ahead to back
            if inner < MIN_CORNER_DEG:
                return [
                    f"the corner between {name!r} and {nxt!r} is {inner:.0f} degrees, "
                    f"below {MIN_CORNER_DEG:.0f}"
                ]
    return []


def _turns_deg(points: np.ndarray) -> np.ndarray:
    """(P - 2,) turning angle at each inner point of a (P, 2) polyline, degrees."""
    d = np.diff(points, axis=0)
    heading = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    return np.abs((np.diff(heading) + 180.0) % 360.0 - 180.0)


def _edge_length(outline: Outline, resolution: str | float) -> float:
    if isinstance(resolution, str):
        if resolution not in RESOLUTIONS:
            raise ValueError(
                f"unknown resolution {resolution!r}: valid are {list(RESOLUTIONS)} or an edge "
                f"length in metres within {EDGE_LENGTH_RANGE}"
            )
        area = sum(shapely.Polygon(outline.polygon(lay)).area for lay in (FRONT, BACK))
        h = float(np.sqrt(_VERTS_PER_AREA * area / RESOLUTIONS[resolution]))
        return float(np.clip(h, *DEFAULT_EDGE_LIMITS)) if resolution == "default" else h
    h = float(resolution)
    if not (EDGE_LENGTH_RANGE[0] <= h <= EDGE_LENGTH_RANGE[1]):
        raise ValueError(
            f"resolution {resolution!r} m is out of range: valid edge lengths are "
            f"{EDGE_LENGTH_RANGE} m, or one of {list(RESOLUTIONS)}"
        )
    return h


def _build(category, seed, shape, resolution, layer_gap, canonical: _Canonical) -> Garment:
    return garment_from_outline(
        category,
        build_outline(category, shape),
        seed=seed,
        shape={k: float(v) for k, v in shape.items()},
        keypoints=keypoint_specs(category, shape),
        parts=lambda xy: part_labels(category, shape, xy),
        resolution=resolution,
        layer_gap=layer_gap,
        canonical=canonical,
    )


def garment_from_outline(
    category: str,
    outline: Outline,
    *,
    seed: int,
    shape: dict[str, float],
    keypoints: list,
    parts,
    resolution: str | float,
    layer_gap: float,
    canonical: _Canonical | None = None,
    source: str = "",
) -> Garment:
    """Meshes ``outline`` (curves named as the category's) into a garment: template coordinates
    by the harmonic map onto the reference, ``keypoints`` (``KeypointSpec`` list) on its curves,
    ``parts(xy)`` -> (V,) part labels of (V, 2) outline-frame positions (or None: each vertex
    takes the part of the reference vertex nearest in template coordinates), the skeleton."""
    canonical = _canonical(category) if canonical is None else canonical
    h = _edge_length(outline, resolution)
    shell = mesh_outline(outline, h)
    while resolution == "tiny" and len(shell.xy) > 500:
        h *= 1.08
        shell = mesh_outline(outline, h)

    tpl_xy = (harmonic_template(shell, canonical.outline) - canonical.centre) / canonical.scale
    tpl_z = np.where(shell.on_seam, 0.0, np.where(shell.layer == FRONT, 1.0, -1.0))
    template = np.concatenate([tpl_xy, tpl_z[:, None]], axis=1).astype(np.float32)

    centre = 0.5 * (shell.xy.min(axis=0) + shell.xy.max(axis=0))
    z = np.where(shell.on_seam, 0.5, shell.layer.astype(np.float64)) * layer_gap
    vertices = np.concatenate([shell.xy - centre, z[:, None]], axis=1).astype(np.float32)

    named = {}
    for spec in keypoints:
        ids = shell.curve_ids[spec.curve, FRONT if spec.layer is None else spec.layer]
        named[spec.name] = int(ids[round(spec.t * (len(ids) - 1))])

    labels = canonical.parts_at(template) if parts is None else parts(shell.xy)
    garment = Garment(
        category=category,
        seed=seed,
        shape=shape,
        vertices=vertices,
        faces=shell.faces,
        template=template,
        parts=np.asarray(labels).astype(np.int32),
        part_names=list(PART_NAMES[category]),
        layer=shell.layer.astype(np.int8),
        on_seam=shell.on_seam,
        keypoints=named,
        skeleton=np.zeros(0, dtype=np.int32),
        edge_length=float(h),
        layer_gap=float(layer_gap),
        source=source,
    )
    if len(canonical.skeleton_targets):
        garment.skeleton = skeleton_of(garment, canonical.skeleton_targets)
    return garment


def skeleton_of(garment: Garment, targets: np.ndarray) -> np.ndarray:
    """(K,) int32 vertex ids: for each (K, 3) template target (x, y, layer z = +-1), the vertex of
    that layer (seams count for both) nearest in template x, y; -1 where that vertex lies farther
    than one mean template-space edge from the target, i.e. the garment has no cloth there (a
    sleeve place on a sleeveless top), so the point is missing rather than moved elsewhere."""
    a, b = (
        garment.template[garment.faces[:, [0, 1, 2]]],
        garment.template[garment.faces[:, [1, 2, 0]]],
    )
    tolerance = float(np.linalg.norm((a - b)[..., :2], axis=-1).mean())  # template units
    out = np.empty(len(targets), dtype=np.int32)
    for k, (x, y, z) in enumerate(targets):
        on_layer = (garment.template[:, 2] == z) | garment.on_seam
        ids = np.flatnonzero(on_layer)
        d = np.hypot(garment.template[ids, 0] - x, garment.template[ids, 1] - y)
        out[k] = ids[np.argmin(d)] if d.min() <= tolerance else -1
    return out


class _Canonical:
    """A category's template frame: the reference garment's outline, where it sits (centre and
    scale map it into [-1, 1]), and the skeleton targets placed on it."""

    def __init__(self, category: str):
        self.outline = build_outline(category, REFERENCE[category])
        poly = np.concatenate([self.outline.polygon(FRONT), self.outline.polygon(BACK)])
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        self.centre = 0.5 * (lo + hi)
        self.scale = 0.5 * float((hi - lo).max())
        self.skeleton_targets = np.zeros((0, 3), dtype=np.float32)  # none while building ref
        ref = _build(category, 0, REFERENCE[category], "default", DEFAULT_LAYER_GAP, self)
        self.skeleton_targets = _skeleton_targets(ref)
        self.reference = ref

    def parts_at(self, template: np.ndarray) -> np.ndarray:
        """(V,) part label of each (V, 3) template place: the reference vertex's of the same
        layer (seams count for both) nearest in template x, y."""
        from scipy.spatial import cKDTree

        ref = self.reference
        out = np.empty(len(template), dtype=np.int64)
        for z in (1.0, -1.0, 0.0):
            mine = template[:, 2] == z
            theirs = (ref.template[:, 2] == z) | ref.on_seam | (z == 0.0)
            _, nearest = cKDTree(ref.template[theirs, :2]).query(template[mine, :2])
            out[mine] = ref.parts[np.flatnonzero(theirs)[nearest]]
        return out


def _skeleton_targets(ref: Garment) -> np.ndarray:
    """(2 * SKELETON_PER_LAYER, 3): farthest-point samples of the reference garment's front layer
    in template x, y, seeded with its front keypoints (corners, ends), then the same places on
    the back layer."""
    front = np.flatnonzero(ref.template[:, 2] >= 0)
    xy = ref.template[front, :2].astype(np.float64)
    seeds = [int(np.flatnonzero(front == v)[0]) for v in ref.keypoints.values() if v in front]
    chosen = list(dict.fromkeys(seeds))[:SKELETON_PER_LAYER]
    dist = np.min(np.linalg.norm(xy[:, None] - xy[chosen][None], axis=-1), axis=1)
    while len(chosen) < SKELETON_PER_LAYER:
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(xy - xy[chosen[-1]], axis=1))
    pts = xy[chosen]
    return np.concatenate([np.c_[pts, np.ones(len(pts))], np.c_[pts, -np.ones(len(pts))]]).astype(
        np.float32
    )


@functools.cache
def _canonical(category: str) -> _Canonical:
    return _Canonical(category)

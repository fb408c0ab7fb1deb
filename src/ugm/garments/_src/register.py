"""Registering a flat garment silhouette to its category's procedural pattern.

The category's pattern (``patterns.build_outline``) is fitted to the silhouette: its shape
parameters (within their ranges), a shift and a small turn are least-squares fitted so that
the pattern's outline and the silhouette lie on each other (point-to-outline distances both
ways), for each of the four quarter turns the silhouette may stand in (the best start is
fitted) and, for tops and dresses, with and without sleeves. The fitted pattern's corners, put
on the silhouette, cut it into the pattern's named curves (hem, side, cuff, ...), so the
silhouette meshes and maps onto the template like a procedural garment: every curve onto the
same curve of the category's reference at the same arc-length fraction. How far the fitted
outline stays from the silhouette says how well the category fits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import shapely
from scipy.spatial import cKDTree

from ugm.garments._src.outline import BACK, FRONT, Curve, Outline
from ugm.garments._src.patterns import build_outline
from ugm.garments._src.shapes import PARAMS, REFERENCE, failed_rules

MAX_FIT = 0.04  # RMS outline distance after the fit, share of the garment's height
_SAMPLES = 160  # points along each outline in the fit
_MAX_TURN = np.radians(20.0)  # the fitted turn stays within this of the quarter turn
_FIRST_ITERATIONS, _ITERATIONS = 8, 60
_TRIES = 4  # starts refined in turn until one fits well (_GOOD_FIT) or all are tried
_GOOD_FIT = 0.01
_RULE_PENALTY = 0.5  # residual of a broken shape rule (legs crossing, ...), share of height
_RANDOM_STARTS = 24  # random shapes tried as starts besides the reference  # least-squares iterations: every start, the best


@dataclass
class Registration:
    """The silhouette as the category's named curves.

    Attributes:
        outline: the garment's outline (metres, upright, the fitted pattern's frame).
        shape: the fitted shape parameters (as ``make_garment`` takes them).
        fit: RMS distance between the silhouette and the fitted outline, share of its height.
    """

    outline: Outline
    shape: dict[str, float]
    fit: float


def register(category: str, silhouette: np.ndarray, front: shapely.Polygon) -> Registration:
    """Fits the category's pattern to a (P, 2) counter-clockwise silhouette (metres);
    ``front`` (the front layer's own silhouette, same frame) gives the front neckline.

    Raises:
        ValueError: the fitted corners do not follow each other around the silhouette.
    """
    target = _Target(silhouette)
    variants = [{}]
    if "sleeve_length" in PARAMS[category]:
        variants.append({"sleeve_length": 0.0})
    problems = [_Problem(category, fixed, target) for fixed in variants]
    # every variant from its two best starts a little, then the best one to the end
    rng = np.random.default_rng(0)
    runs = [(p, p.solve(x0, _FIRST_ITERATIONS)) for p in problems for x0 in p.starts(4, rng)]
    found: Registration | None = None
    why = ""
    for problem, first in sorted(runs, key=lambda run: run[1].cost)[:_TRIES]:
        best = problem.result(problem.solve(first.x, _ITERATIONS))
        if found is not None and best.fit >= found.fit:
            continue
        shape, (angle, shift) = best.shape, best.pose
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        # The silhouette taken into the pattern's frame (undoing the fitted pose): upright.
        own = (target.ring - shift) @ rotation
        front_own = shapely.transform(front, lambda p, s=shift, r=rotation: (p - s) @ r)
        try:
            outline = _cut(own, build_outline(category, shape), front_own)
        except ValueError as err:  # a poor local fit: the next start
            why = str(err)
            continue
        found = Registration(outline, shape, best.fit)
        if found.fit < _GOOD_FIT:
            break
    if found is None:
        raise ValueError(why)
    return found


class _Target:
    """The silhouette: its ring, dense samples with a KD-tree, even samples, its height."""

    def __init__(self, silhouette: np.ndarray):
        self.ring = np.asarray(silhouette, dtype=np.float64)
        size = float(np.ptp(self.ring, axis=0).max())
        self.dense = _resample_closed(
            self.ring, max(_SAMPLES, int(_perimeter(self.ring) / (size * 0.004)))
        )
        self.tree = cKDTree(self.dense)
        self.samples = _resample_closed(self.ring, _SAMPLES)


@dataclass
class _Fit:
    shape: dict[str, float]
    pose: tuple[float, np.ndarray]  # turn (radians) and shift (m) taking the pattern onto it
    cost: float
    fit: float


class _Problem:
    """Least-squares fit of the pattern's free shape parameters (those not ``fixed``) and its
    pose (a turn and a shift) to the target: point-to-outline distances both ways."""

    def __init__(self, category: str, fixed: dict[str, float], target: _Target):
        self.category, self.fixed, self.target = category, fixed, target
        params = PARAMS[category]
        self.free = [name for name in params if name not in fixed]
        self.low = np.array([params[n].low for n in self.free] + [-np.inf] * 3)
        self.high = np.array([params[n].high for n in self.free] + [np.inf] * 3)
        self.height = float(np.ptp(target.ring[:, 1]))
        spans = [params[n].high - params[n].low for n in self.free]
        self.scale = np.array([*spans, 1.0, self.height, self.height])

    def unpack(self, x: np.ndarray) -> tuple[dict[str, float], float, np.ndarray]:
        values = dict(zip(self.free, (float(v) for v in x[: len(self.free)]), strict=True))
        shape = {**self.fixed, **values}
        return {n: shape[n] for n in PARAMS[self.category]}, float(x[-3]), x[-2:]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        shape, angle, shift = self.unpack(np.clip(x, self.low, self.high))
        poly = _placed(build_outline(self.category, shape).polygon(BACK), angle, shift)
        mine = _resample_closed(poly, 2 * _SAMPLES)
        to_target = _to_polyline(mine[::2], self.target.dense, self.target.tree)
        to_mine = _to_polyline(self.target.samples, mine, cKDTree(mine))
        broken = len(failed_rules(self.category, shape)) * _RULE_PENALTY * self.height
        return np.concatenate([to_target, to_mine, [broken]]) / np.sqrt(2 * _SAMPLES)

    def starts(self, count: int, rng: np.random.Generator) -> list[np.ndarray]:
        """Of the reference shape and _RANDOM_STARTS shapes drawn from the parameter ranges,
        the best at each quarter turn (box centres on each other); the ``count`` best turns."""
        params = PARAMS[self.category]
        reference = {**REFERENCE[self.category], **self.fixed}
        shapes = [reference] + [
            {
                **reference,
                **{n: float(rng.uniform(params[n].low, params[n].high)) for n in self.free},
            }
            for _ in range(_RANDOM_STARTS)
        ]
        starts = []
        for shape in shapes:
            poly = build_outline(self.category, shape).polygon(BACK)
            for turn in range(4):
                angle = np.pi / 2 * turn
                shift = _bbox_centre(self.target.ring) - _bbox_centre(_placed(poly, angle, 0.0))
                x0 = np.array([shape[n] for n in self.free] + [angle, *shift])
                starts.append((float(np.sum(self.residuals(x0) ** 2)), turn, x0))
        per_turn = [
            min((s for s in starts if s[1] == turn), key=lambda s: s[0]) for turn in range(4)
        ]
        return [x0 for *_, x0 in sorted(per_turn, key=lambda s: s[:2])[:count]]

    def solve(self, x0: np.ndarray, iterations: int):
        lo, hi = self.low.copy(), self.high.copy()
        turn = np.round(x0[-3] / (np.pi / 2)) * np.pi / 2
        lo[-3], hi[-3] = turn - _MAX_TURN, turn + _MAX_TURN
        return scipy.optimize.least_squares(
            self.residuals,
            np.clip(x0, lo, hi),
            bounds=(lo, hi),
            x_scale=self.scale,
            diff_step=1e-4,
            max_nfev=iterations,
            ftol=1e-6,
            xtol=1e-6,
            gtol=1e-6,
        )

    def result(self, solution) -> _Fit:
        shape, angle, shift = self.unpack(solution.x)
        rms = float(np.sqrt(2 * solution.cost))  # the residuals are divided by sqrt(2 N)
        height = float(np.ptp(build_outline(self.category, shape).polygon(BACK)[:, 1]))
        return _Fit(shape, (angle, shift), float(solution.cost), rms / max(height, 1e-9))


def _cut(own: np.ndarray, pattern: Outline, front: shapely.Polygon) -> Outline:
    """The silhouette ring ``own`` cut into the pattern's curves where the pattern's corners
    fall on it (each pattern corner moved to the nearest place of the ring), the front neckline
    from ``front``'s boundary."""
    loop = pattern.loops[BACK]
    dense = _resample_closed(own, 4 * _SAMPLES)
    length = _perimeter(own)
    s = np.arange(len(dense)) * length / len(dense)  # arc length of each dense point
    at: list[float] = []
    for name in loop:  # each corner at the nearest ring place after the one before
        d = np.linalg.norm(dense - pattern.curves[name].points[0], axis=1)
        if at:
            ahead = (s - at[-1]) % length
            d[(ahead < 1e-3 * length) | (ahead > 0.5 * length)] = np.inf
        at.append(float(s[np.argmin(d)]))
    at = np.asarray(at)
    gaps = np.diff(np.concatenate([at, at[:1] + length])) % length
    if not np.isclose(gaps.sum(), length, rtol=1e-6) or gaps.min() < 1e-3 * length:
        raise ValueError(
            "the fitted pattern's corners do not follow each other around the silhouette"
        )
    out = Outline({}, {})
    for name, a, gap in zip(loop, at, gaps, strict=True):
        out.add(Curve(name, _ring_path(own, a, gap), pattern.curves[name].opening))
    out.loops[BACK] = list(loop)
    out.loops[FRONT] = list(pattern.loops[FRONT])
    back_only = [n for n in loop if n not in pattern.loops[FRONT]]
    for name in out.loops[FRONT]:
        if name not in out.curves:  # the front neck: an opening of the front layer only
            out.add(Curve(name, _front_path(front, out.curves[back_only[0]].points), True))
    return out


def _ring_path(ring: np.ndarray, start: float, span: float) -> np.ndarray:
    """(Q, 2) the closed ring's polyline from arc length ``start`` over ``span`` (wrapping),
    its own vertices inside kept."""
    closed = np.concatenate([ring, ring[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    length = s[-1]
    offset = (s[:-1] - start) % length
    inner = np.sort(offset[(offset > 1e-9) & (offset < span - 1e-9)])
    t = np.mod(start + np.concatenate([[0.0], inner, [span]]), length)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=-1)


def _front_path(front: shapely.Polygon, back: np.ndarray) -> np.ndarray:
    """The front silhouette's boundary from the back curve's first point to its last (the way
    the outline runs), ends pinned to the back curve's; the back curve itself where the front
    silhouette has no such stretch (it follows the back curve, or is missing)."""
    if front.is_empty:
        return back
    coords = np.asarray(shapely.geometry.polygon.orient(front, 1.0).exterior.coords)[:-1]
    ring = shapely.LinearRing(coords)
    a, b = (ring.project(shapely.Point(p)) for p in (back[0], back[-1]))
    span = (b - a) % ring.length
    back_length = _perimeter(back, closed=False)
    if not 0.5 * back_length < span < 3.0 * back_length:
        return back
    path = _ring_path(coords, a, span)
    path[0], path[-1] = back[0], back[-1]
    return path


def _to_polyline(points: np.ndarray, ring: np.ndarray, tree: cKDTree) -> np.ndarray:
    """(N,) distance of (N, 2) points to the closed (M, 2) polyline ``ring`` (``tree`` its
    KD-tree): to the two segments beside each point's nearest ring vertex."""
    _, k = tree.query(points)
    m = len(ring)
    out = np.full(len(points), np.inf)
    for start in (k - 1, k):
        a, b = ring[start % m], ring[(start + 1) % m]
        ab, ap = b - a, points - a
        t = np.clip((ap * ab).sum(1) / np.maximum((ab**2).sum(1), 1e-18), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(ap - t[:, None] * ab, axis=1))
    return out


def _placed(poly: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return poly @ rotation.T + shift


def _bbox_centre(pts: np.ndarray) -> np.ndarray:
    return (pts.min(axis=0) + pts.max(axis=0)) / 2


def _perimeter(pts: np.ndarray, *, closed: bool = True) -> float:
    p = np.concatenate([pts, pts[:1]]) if closed else pts
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _resample_closed(polygon: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) points evenly spaced along the closed (P, 2) polygon, from its first point."""
    closed = np.concatenate([polygon, polygon[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n, endpoint=False)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=-1)

"""Flat garment outlines: named boundary curves, each a seam or an opening.

A garment laid flat is two layers (front over back) with the same silhouette, sewn together
along the seams and open at the openings. An :class:`Outline` holds the silhouette as a closed,
counter-clockwise loop of named curves per layer. Seam curves are shared by both layers (their
vertices belong to both rims); an opening curve belongs to one layer only, so the two layers stay
apart there (the front neck may even follow a different curve than the back neck).

All coordinates are metres in the table plane: x towards the garment's own left (as worn, lying
front up), y towards the neck or waist.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FRONT, BACK = 1, 0
LAYER_NAMES = {FRONT: "front", BACK: "back"}


@dataclass(frozen=True)
class Curve:
    """One boundary curve of the outline.

    Attributes:
        name: unique name within the outline, e.g. ``"side_left"``.
        points: (P, 2) float64 dense polyline in metres, first point to last, P >= 2.
        opening: True where the garment is open (neck, hem, cuffs, waist, leg openings).
    """

    name: str
    points: np.ndarray
    opening: bool = False

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def at(self, t: np.ndarray) -> np.ndarray:
        """Points at normalised arc-length parameters ``t`` in [0, 1], (T, 2)."""
        return polyline_at(self.points, t)

    def mirrored(self, name: str) -> Curve:
        """The curve mirrored across x = 0 and reversed, so a left-side curve of a
        counter-clockwise loop becomes the right-side curve of the same loop."""
        return Curve(name, mirror(self.points), self.opening)


@dataclass
class Outline:
    """The flat silhouette of a garment.

    Attributes:
        curves: every curve by name.
        loops: for each layer (``FRONT``, ``BACK``) the curve names of its closed
            counter-clockwise loop; consecutive curves meet end to start.
        virtual: named polylines inside the garment that a curve of another garment of the
            category may map to in template space (e.g. the sleeve root of a sleeved top, onto
            which a sleeveless top's armhole maps).
    """

    curves: dict[str, Curve]
    loops: dict[int, list[str]]
    virtual: dict[str, np.ndarray] = field(default_factory=dict)

    def template_curve(self, name: str) -> np.ndarray:
        """The (P, 2) polyline that curve ``name`` of any garment of the category maps to,
        when ``self`` is the category's canonical outline."""
        if name in self.curves:
            return self.curves[name].points
        return self.virtual[name]

    def add(self, *curves: Curve) -> None:
        for curve in curves:
            if curve.name in self.curves:
                raise ValueError(f"duplicate curve name {curve.name!r}")
            self.curves[curve.name] = curve

    def polygon(self, layer: int) -> np.ndarray:
        """(P, 2) closed polygon of one layer's loop (last point not repeated)."""
        return np.concatenate([self.curves[name].points[:-1] for name in self.loops[layer]])

    def check_closed(self, *, tol: float = 1e-9) -> None:
        for layer, names in self.loops.items():
            for a, b in zip(names, [*names[1:], names[0]], strict=True):
                gap = np.linalg.norm(self.curves[a].points[-1] - self.curves[b].points[0])
                if gap > tol:
                    raise AssertionError(
                        f"{LAYER_NAMES[layer]} loop: curve {a!r} ends {gap:.3g} m from {b!r}"
                    )


def mirror(points: np.ndarray) -> np.ndarray:
    """(P, 2) polyline mirrored across x = 0 and reversed (left curve of a counter-clockwise
    loop to the matching right curve)."""
    return (points * np.array([-1.0, 1.0]))[::-1].copy()


def polyline_at(points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points at normalised arc-length parameters ``t`` (T,) along a (P, 2) polyline."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * s[-1]
    x = np.interp(target, s, points[:, 0])
    y = np.interp(target, s, points[:, 1])
    return np.stack([x, y], axis=-1)


def line(a, b, *, n: int = 2) -> np.ndarray:
    """(n, 2) straight polyline from a to b."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def bezier(*control, n: int = 48) -> np.ndarray:
    """(n, 2) Bezier curve of any degree, from its first to its last control point."""
    pts = np.asarray(control, dtype=np.float64)  # (C, 2)
    t = np.linspace(0.0, 1.0, n)[:, None, None]  # (n, 1, 1)
    work = np.broadcast_to(pts, (n, *pts.shape))  # (n, C, 2)
    while work.shape[1] > 1:  # de Casteljau
        work = (1 - t) * work[:, :-1] + t * work[:, 1:]
    return work[:, 0]


def smooth_path(points, *, n: int = 64) -> np.ndarray:
    """(about n, 2) centripetal Catmull-Rom path through the given points, ends included.

    The centripetal form never overshoots into a cusp, however unevenly the points are spaced.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 2:
        return line(p[0], p[1], n=n)
    ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ext, axis=0), axis=1) ** 0.5)])
    per_span = max(2, n // (len(p) - 1))
    out = []
    for i in range(len(p) - 1):  # Barry-Goldman pyramid over knots t0..t3
        (p0, p1, p2, p3), (t0, t1, t2, t3) = ext[i : i + 4], knots[i : i + 4]
        t = np.linspace(t1, t2, per_span, endpoint=False)[:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
    out.append(p[-1:])
    return np.concatenate(out)


def resample(
    curve: Curve, spacing: float, *, min_intervals: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform arc-length samples of a curve, both ends included.

    Returns:
        points: (n + 1, 2) float64, metres.
        t: (n + 1,) float64 normalised arc-length parameters, 0 to 1.
    """
    n = max(min_intervals, round(curve.length / spacing))
    t = np.linspace(0.0, 1.0, n + 1)
    return curve.at(t), t

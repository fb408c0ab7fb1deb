"""Task metrics on cloth states: coverage, mask IoU, keypoint distances and a hang check.

NumPy only. Positions are (V, 3) arrays in metres, z up, the table plane at ``table_z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ugm.garments import Garment

__all__ = [
    "HangResult",
    "coverage",
    "coverage_area",
    "footprint_iou",
    "hang_check",
    "keypoint_distances",
    "mask_iou",
    "surface_samples",
]

SOFTGYM_RADIUS = 0.00625  # SoftGym's cloth particle radius, m


def coverage_area(
    positions: np.ndarray, *, radius: float = SOFTGYM_RADIUS, grid: int = 100
) -> float:
    """Area the particles cover on the table, SoftGym's particle-grid estimate, m².

    The rule is SoftGym's ``_get_current_covered_area``: the particles' (x, y) bounding box is
    cut into ``grid`` x ``grid`` cells of size ``(max - min) / grid`` per axis; each particle
    covers the cells with index ``round((p - min - radius) / size) <= i <
    round((p - min + radius) / size)`` in x and likewise in y (clipped to the grid), i.e. about
    the cells whose centres lie in the axis-aligned square of half-side ``radius`` around it.
    The area is the number of covered cells times the cell area. The cells are marked at once
    with a 2-D difference array, not a loop over particles.

    The estimate only reads a flat garment as solid when ``radius`` is at least about half the
    particle spacing (SoftGym's particles are ``radius`` apart); for a coarser mesh pass a
    larger radius.

    Args:
        positions: (V, 3) particle positions, metres; only x and y are used.
        radius: half-side of the square each particle covers, metres.
        grid: cells per side of the lattice.

    Returns:
        The covered area, m²; 0.0 when the particles span no area (all on one line in x or y).

    Raises:
        ValueError: bad shape, NaN or infinite positions, or a bad ``radius`` or ``grid``.
    """
    p = _points("positions", positions)[:, :2]
    if not (np.isfinite(radius) and radius >= 0.0):
        raise ValueError(f"radius must be a finite number >= 0 m, got {radius!r}")
    if not isinstance(grid, int | np.integer) or grid < 1:
        raise ValueError(f"grid must be an int >= 1, got {grid!r}")
    low = p.min(axis=0)
    size = (p.max(axis=0) - low) / grid
    if np.any(size <= 0.0):
        return 0.0
    offset = p - low
    lo = np.clip(np.round((offset - radius) / size).astype(np.int64), 0, grid)
    hi = np.clip(np.round((offset + radius) / size).astype(np.int64), 0, grid)
    keep = np.all(hi > lo, axis=1)
    lo, hi = lo[keep], hi[keep]
    marks = np.zeros((grid + 1, grid + 1), dtype=np.int64)
    np.add.at(marks, (lo[:, 0], lo[:, 1]), 1)
    np.add.at(marks, (lo[:, 0], hi[:, 1]), -1)
    np.add.at(marks, (hi[:, 0], lo[:, 1]), -1)
    np.add.at(marks, (hi[:, 0], hi[:, 1]), 1)
    covered = marks.cumsum(axis=0).cumsum(axis=1)[:grid, :grid] > 0
    return float(covered.sum() * size[0] * size[1])


def coverage(
    positions: np.ndarray,
    garment: Garment,
    *,
    radius: float = SOFTGYM_RADIUS,
    grid: int = 100,
) -> float:
    """Normalised coverage: SoftGym's covered area of the garment now over that of its flat
    rest state (1.0 for the flat state).

    SoftGym's particles lie ``radius`` apart; ugm's meshes are coarser (edges of 1.4-7 cm), so
    the rule is applied to the cloth surface sampled that densely: each triangle is subdivided
    into a barycentric lattice whose spacing is at most ``radius`` on the flat garment, and
    those samples stand in for SoftGym's particles. The area then measures the cloth, not the
    gaps between mesh vertices.

    Args:
        positions: (V, 3) current positions of the garment's vertices, metres.
        garment: the garment, whose ``vertices`` are its flat state.
        radius, grid: as for :func:`coverage_area`.

    Raises:
        ValueError: as for :func:`coverage_area`, or ``positions`` not of the garment's shape.
    """
    _check_garment_positions(positions, garment)
    flat_edges = garment.vertices[garment.faces] - garment.vertices[np.roll(garment.faces, 1, 1)]
    n = max(1, int(np.ceil(np.linalg.norm(flat_edges, axis=-1).max() / max(radius, 1e-6))))
    flat = coverage_area(
        surface_samples(garment.vertices, garment.faces, n), radius=radius, grid=grid
    )
    if flat <= 0.0:
        raise ValueError(f"{garment!r} covers no area at radius {radius} m, grid {grid}")
    now = coverage_area(surface_samples(positions, garment.faces, n), radius=radius, grid=grid)
    return now / flat


def surface_samples(positions: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    """Points on a triangle mesh: each face's barycentric lattice with ``n`` steps per edge.

    Args:
        positions: (V, 3) vertex positions, metres.
        faces: (F, 3) int triangles.
        n: lattice steps per edge (1 gives the corners only).

    Returns:
        (F * (n + 1) * (n + 2) / 2, 3) float64 points, metres (shared edges repeat).
    """
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n  # (L, 3)
    corners = np.asarray(positions, dtype=np.float64)[faces]  # (F, 3, 3)
    return np.einsum("lk,fkd->fld", bary, corners).reshape(-1, 3)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one shape.

    Args:
        a, b: boolean arrays of the same shape, e.g. (H, W) cloth masks.

    Returns:
        |a & b| / |a | b| in [0, 1]; 1.0 when both masks are empty (they agree).

    Raises:
        ValueError: an argument that is not boolean, or shapes that differ.
    """
    a, b = np.asarray(a), np.asarray(b)
    for name, m in (("a", a), ("b", b)):
        if m.dtype != np.bool_:
            raise ValueError(f"{name} must be a boolean mask, got dtype {m.dtype}")
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same shape, got {a.shape} and {b.shape}")
    union = np.count_nonzero(a | b)
    if union == 0:
        return 1.0
    return np.count_nonzero(a & b) / union


def footprint_iou(
    positions: np.ndarray,
    target: np.ndarray,
    faces: np.ndarray,
    *,
    cell: float = 0.01,
    angles: int = 72,
    mirror: bool = True,
) -> float:
    """IoU of the table footprints of two states of one mesh, where they lie and how they are
    turned set aside: the footprint of ``positions`` is centred on the target's and turned
    (``angles`` even steps of a full turn, and mirrored if ``mirror``: a garment lying back-up
    shows the mirror image) to the best IoU.

    A footprint is the set of ``cell`` x ``cell`` squares of the table plane that the cloth
    surface (sampled at most ``cell / 2`` apart) lies over, seen from above.

    Args:
        positions, target: (V, 3) two states of the mesh, metres.
        faces: (F, 3) int triangles.
        cell: grid cell side, m.
        angles: rotations tried.
        mirror: also try the mirror images.

    Returns:
        The best IoU, in [0, 1].

    Raises:
        ValueError: bad shapes, NaN, or a bad ``cell`` or ``angles``.
    """
    p, t = _points("positions", positions), _points("target", target)
    if p.shape != t.shape:
        raise ValueError(f"positions and target must have one shape, got {p.shape} and {t.shape}")
    if not (np.isfinite(cell) and cell > 0.0):
        raise ValueError(f"cell must be a finite number > 0 m, got {cell!r}")
    if not isinstance(angles, int | np.integer) or angles < 1:
        raise ValueError(f"angles must be an int >= 1, got {angles!r}")
    faces = np.asarray(faces)
    longest = max(
        float(np.linalg.norm(q[faces] - q[np.roll(faces, 1, 1)], axis=-1).max()) for q in (p, t)
    )
    n = max(1, int(np.ceil(longest / (cell / 2))))
    a = surface_samples(p, faces, n)[:, :2]
    b = surface_samples(t, faces, n)[:, :2]
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    half = max(np.linalg.norm(a, axis=1).max(), np.linalg.norm(b, axis=1).max()) + cell
    size = int(np.ceil(2 * half / cell)) + 1

    def raster(xy: np.ndarray) -> np.ndarray:
        ij = np.clip(np.floor((xy + half) / cell).astype(np.int64), 0, size - 1)
        mask = np.zeros((size, size), dtype=bool)
        mask[ij[:, 0], ij[:, 1]] = True
        return mask

    goal = raster(b)
    best = 0.0
    for flip in (1.0, -1.0) if mirror else (1.0,):
        mirrored = a * [flip, 1.0]
        for theta in np.arange(angles) * (2 * np.pi / angles):
            c, s = np.cos(theta), np.sin(theta)
            best = max(best, mask_iou(raster(mirrored @ np.array([[c, s], [-s, c]])), goal))
    return best


def keypoint_distances(
    positions: np.ndarray, garment: Garment, pairs: list[tuple[str, str]]
) -> dict[str, float]:
    """Distances between named keypoints of the garment in a state.

    Args:
        positions: (V, 3) positions of the garment's vertices, metres.
        garment: the garment whose ``keypoints`` name the vertices.
        pairs: keypoint name pairs ``(a, b)``.

    Returns:
        ``{"a-b": distance in metres}`` for each pair, in order.

    Raises:
        KeyError: an unknown keypoint name (the message lists the valid ones).
        ValueError: ``positions`` of the wrong shape, or NaN.
    """
    p = _check_garment_positions(positions, garment)
    out = {}
    for pair in pairs:
        if len(pair) != 2:
            raise ValueError(f"each pair must be two keypoint names, got {pair!r}")
        for name in pair:
            if name not in garment.keypoints:
                raise KeyError(
                    f"unknown keypoint {name!r} of {garment.category}: valid are "
                    f"{sorted(garment.keypoints)}"
                )
        a, b = (garment.keypoints[name] for name in pair)
        out[f"{pair[0]}-{pair[1]}"] = float(np.linalg.norm(p[a] - p[b]))
    return out


@dataclass(frozen=True)
class HangResult:
    """Outcome of :func:`hang_check`.

    Attributes:
        success: held by the rod and not touching the table.
        touching_table: some particle is below ``table_z + contact_tol``.
        held_by_rod: some particle is within ``rod_radius + hold_tol`` of the rod's axis
            segment and the garment's lowest point is above the table plane.
        min_z: the lowest particle's z, metres.
        reason: one line saying why it succeeded or failed.
    """

    success: bool
    touching_table: bool
    held_by_rod: bool
    min_z: float
    reason: str


def hang_check(
    positions: np.ndarray,
    *,
    rod_start: np.ndarray,
    rod_end: np.ndarray,
    rod_radius: float,
    table_z: float = 0.0,
    contact_tol: float = 0.01,
    hold_tol: float = 0.03,
) -> HangResult:
    """Whether a garment hangs on a rod, clear of the table.

    Args:
        positions: (V, 3) particle positions, metres.
        rod_start, rod_end: (3,) ends of the rod's axis, metres.
        rod_radius: rod radius, metres.
        table_z: height of the table plane, metres.
        contact_tol: a particle lower than ``table_z + contact_tol`` touches the table, m.
        hold_tol: a particle within ``rod_radius + hold_tol`` of the axis rests on the rod, m.

    Returns:
        A :class:`HangResult`.

    Raises:
        ValueError: bad shapes, NaN, or negative radius or tolerances.
    """
    p = _points("positions", positions)
    start, end = _vector("rod_start", rod_start), _vector("rod_end", rod_end)
    for name, value in (
        ("rod_radius", rod_radius),
        ("contact_tol", contact_tol),
        ("hold_tol", hold_tol),
    ):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0 m, got {value!r}")
    if not np.isfinite(table_z):
        raise ValueError(f"table_z must be finite, got {table_z!r}")
    min_z = float(p[:, 2].min())
    nearest = float(_segment_distance(p, start, end).min())
    touching = min_z < table_z + contact_tol
    near_rod = nearest <= rod_radius + hold_tol
    held = near_rod and min_z > table_z
    if not near_rod:
        reason = f"not on the rod: nearest particle {nearest:.3f} m from its axis"
    elif touching:
        reason = f"touches the table: lowest point z = {min_z:.3f} m"
    else:
        reason = f"hangs on the rod, lowest point z = {min_z:.3f} m"
    return HangResult(held and not touching, touching, held, min_z, reason)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(V,) distance of each point of (V, 3) p to the segment from a to b."""
    ab = b - a
    length2 = float(ab @ ab)
    t = np.zeros(len(p)) if length2 == 0.0 else np.clip((p - a) @ ab / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _points(name: str, value) -> np.ndarray:
    """``value`` as a (V, 3) float64 array, V >= 1, finite."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
        raise ValueError(f"{name} must have shape (V, 3), V >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has NaN or infinite values")
    return a


def _vector(name: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite (3,) point in m, got {value!r}")
    return a


def _check_garment_positions(positions, garment: Garment) -> np.ndarray:
    p = _points("positions", positions)
    if p.shape != garment.vertices.shape:
        raise ValueError(
            f"positions must have the garment's shape {garment.vertices.shape}, got {p.shape}"
        )
    return p

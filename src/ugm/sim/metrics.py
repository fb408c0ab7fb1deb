"""Metrics on cloth states: coverage, mask IoU, keypoint distances, a hang check, the
front/back layer order (whether the simulator let one layer pass through the other) and the
mesh's self-intersections.

NumPy only. Positions are (V, 3) arrays in metres, z up, the table plane at ``table_z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ugm.garments import Garment

__all__ = [
    "HangResult",
    "LayerOrder",
    "coverage",
    "coverage_area",
    "footprint_iou",
    "hang_check",
    "keypoint_distances",
    "layer_order",
    "layer_pairs",
    "mask_iou",
    "self_intersections",
    "surface_samples",
]

SOFTGYM_RADIUS = 0.00625  # SoftGym's cloth particle radius, m
TOPOLOGICAL_RINGS = 3  # layer_pairs leaves out pairs this few mesh edges apart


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


@dataclass(frozen=True)
class LayerOrder:
    """The front/back order of a double-layer garment's flat-state vertex-triangle pairs.

    Attributes:
        pairs: pairs checked (those whose vertex is still over its triangle, near it).
        crossed: of those, pairs whose vertex lies on the outer side of its triangle: one
            layer passed through the other there.
        total: all pairs of the garment (checked or not).
    """

    pairs: int
    crossed: int
    total: int


def layer_pairs(garment: Garment) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flat state's vertex-triangle pairs across the two layers.

    Each vertex of one layer (seams and the rims of openings left out) is paired with the
    triangle of the other layer straight below or above it in the flat state, triangles at an
    opening left out (there a layer may fold round the other's free edge without passing
    through it).

    Returns:
        vertex (N,) int64 ids; triangle (N,) int64 face ids; bary (N, 3) float64 barycentric
        weights of the vertex's flat (x, y) in its triangle.
    """
    v = np.asarray(garment.vertices, dtype=np.float64)
    faces = np.asarray(garment.faces, dtype=np.int64)
    normal_z = _face_normals(v, faces)[:, 2]
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    rim = np.zeros(len(v), dtype=bool)
    rim[uniq[count == 1].ravel()] = True
    usable_face = ~rim[faces].any(axis=1)
    usable_vertex = ~rim & ~np.asarray(garment.on_seam, dtype=bool)
    layer = np.asarray(garment.layer)
    near = _within_rings(len(v), faces, TOPOLOGICAL_RINGS)
    out_v, out_t, out_b = [], [], []
    for vertex_layer, face_side in ((1, normal_z < 0), (0, normal_z > 0)):
        ids = np.flatnonzero(usable_vertex & (layer == vertex_layer))
        tris = np.flatnonzero(face_side & usable_face)
        if len(ids) == 0 or len(tris) == 0:
            continue
        # candidates: the triangles with the nearest centroids (flat x, y), then the one that
        # holds the vertex
        centroids = v[faces[tris], :2].mean(axis=1)
        k = min(16, len(tris))
        _, cand = cKDTree(centroids).query(v[ids, :2], k=k)
        cand = tris[cand.reshape(len(ids), k)]  # (n, k) face ids
        corners = v[faces[cand], :2]  # (n, k, 3, 2)
        bary = _barycentric_2d(
            v[ids, :2], corners[..., 0, :], corners[..., 1, :], corners[..., 2, :]
        )
        inside = (bary >= -1e-9).all(axis=2)
        has = inside.any(axis=1)
        first = inside.argmax(axis=1)
        rows = np.flatnonzero(has)
        out_v.append(ids[has])
        out_t.append(cand[rows, first[has]])
        out_b.append(bary[rows, first[has]])
    if not out_v:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    vertex, tri, bary = (np.concatenate(x) for x in (out_v, out_t, out_b))
    # a vertex a few rings from its triangle (beside a seam) may fold round the seam, and
    # Newton's VBD ignores contacts that close (particle_topological_contact_filter_threshold)
    corners = faces[tri]
    close = np.zeros(len(vertex), dtype=bool)
    for k in range(3):
        close |= np.asarray(near[vertex, corners[:, k]]).ravel() > 0
    return vertex[~close], tri[~close], bary[~close]


def layer_order(
    garment: Garment,
    positions: np.ndarray,
    *,
    max_distance: float | None = None,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    exclude: np.ndarray | None = None,
) -> LayerOrder:
    """Whether the two layers of ``garment`` kept their order in the state ``positions``.

    For every flat-state pair of :func:`layer_pairs` (a vertex and the triangle of the other
    layer below or above it) the vertex starts on the triangle's inner side (against the
    triangle's outward normal). Cloth that never passes through itself keeps it there as long
    as the vertex stays over its triangle: so a pair whose vertex now projects into its
    triangle, within ``max_distance`` of its plane, but lies on the outer side has crossed.
    Pairs that moved apart (the vertex off its triangle or farther) are not checked.

    Args:
        garment: the garment, in its flat rest state.
        positions: (V, 3) its particle positions now, metres.
        max_distance: pairs farther than this from their triangle's plane are not checked, m
            (default: 1.1 x the flat state's layer gap; a layer pushed through the other by the
            solver stays in contact with it, within the contact margin, while a vertex that
            went round its triangle's edge, or a coarse triangle spanning a sharp fold, can
            leave it centimetres off the plane on either side).
        pairs: :func:`layer_pairs` of the garment, if already computed.
        exclude: (V,) bool, vertices whose pairs are not checked (e.g. the particles a
            gripper held, ``GarmentSim.held_particles``: a gripper's pinch moves them as
            one, without the solver's truncation).

    Returns:
        A :class:`LayerOrder`; the flat state itself has ``crossed == 0``.
    """
    p = _check_garment_positions(positions, garment)
    limit = 1.1 * garment.layer_gap if max_distance is None else float(max_distance)
    if not (np.isfinite(limit) and limit > 0):
        raise ValueError(f"max_distance must be a finite number > 0 m, got {max_distance!r}")
    vertex, tri, _ = layer_pairs(garment) if pairs is None else pairs
    corners = p[np.asarray(garment.faces, dtype=np.int64)[tri]]  # (N, 3, 3)
    normal = _face_normals_of(corners)
    signed = ((p[vertex] - corners[:, 0]) * normal).sum(axis=1)  # > 0: outer side
    foot = p[vertex] - signed[:, None] * normal
    bary = _barycentric_3d(foot, corners)
    checked = (bary >= -0.01).all(axis=1) & (np.abs(signed) <= limit)
    if exclude is not None:
        skip = np.asarray(exclude, dtype=bool)
        if skip.shape != (len(p),):
            raise ValueError(f"exclude must be a ({len(p)},) bool array, got shape {skip.shape}")
        faces = np.asarray(garment.faces, dtype=np.int64)
        checked &= ~skip[vertex] & ~skip[faces[tri]].any(axis=1)
    crossed = checked & (signed > 0)
    return LayerOrder(int(checked.sum()), int(crossed.sum()), len(vertex))


def self_intersections(garment: Garment, positions: np.ndarray, *, rings: int = 2) -> int:
    """How many of the garment's mesh edges pass through one of its triangles in the state
    ``positions`` ((V, 3), m): (edge, triangle) pairs whose segment crosses the triangle,
    counted when no vertex of the edge is within ``rings`` mesh edges of a vertex of the
    triangle. Cloth that never passes through itself has none; pairs that close in the mesh
    are left out, since Newton's self-contact ignores them (its topological filter, 2 rings)
    and a coarse mesh folded sharply lets them cross without any layer passing another.
    :func:`layer_order` sees a crossing only where a flat-state pair is still stacked; this
    sees it anywhere."""
    p = _check_garment_positions(positions, garment)
    faces = np.asarray(garment.faces, dtype=np.int64)
    edges = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    near = _within_rings(len(p), faces, rings)
    tri = p[faces]  # (F, 3, 3)
    lo, hi = tri.min(axis=1), tri.max(axis=1)  # (F, 3) boxes
    count = 0
    for start in range(0, len(edges), 512):  # (512, F) box tests at a time
        e = edges[start : start + 512]
        a, b = p[e[:, 0]], p[e[:, 1]]
        box = np.all(
            (np.minimum(a, b)[:, None] <= hi[None]) & (np.maximum(a, b)[:, None] >= lo[None]),
            axis=2,
        )
        ei, fi = np.nonzero(box)
        hits = _segment_crosses_triangle(a[ei], b[ei], tri[fi])
        ei, fi = ei[hits], fi[hits]
        if len(ei) == 0:
            continue
        close = np.zeros(len(ei), dtype=bool)
        for k in range(2):
            for j in range(3):
                close |= np.asarray(near[e[ei, k], faces[fi, j]]).ravel() > 0
        count += int((~close).sum())
    return count


def _segment_crosses_triangle(a: np.ndarray, b: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N,) whether each segment from ``a`` to ``b`` ((N, 3) each) crosses its (N, 3, 3)
    triangle (Moller-Trumbore; a segment in the triangle's plane does not count)."""
    d, e1, e2 = b - a, tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    det = (e1 * h).sum(axis=1)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = a - tri[:, 0]
    u = inv * (s * h).sum(axis=1)
    qv = np.cross(s, e1)
    v = inv * (d * qv).sum(axis=1)
    t = inv * (e2 * qv).sum(axis=1)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def _within_rings(n: int, faces: np.ndarray, rings: int):
    """(n, n) sparse CSR matrix, nonzero where two vertices are at most ``rings`` mesh edges
    apart."""
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    adjacency = sparse.coo_matrix(
        (np.ones(2 * len(edges)), (edges.ravel(), edges[:, ::-1].ravel())), shape=(n, n)
    ).tocsr()
    step = adjacency + sparse.identity(n, format="csr")
    near = sparse.identity(n, format="csr")
    for _ in range(rings):
        near = (near @ step).tocsr()
        near.data[:] = 1.0
    return near


def _face_normals(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return _face_normals_of(v[faces])


def _face_normals_of(corners: np.ndarray) -> np.ndarray:
    """(N, 3) unit normals of the (N, 3, 3) triangles (right-handed corner order)."""
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-18)


def _barycentric_2d(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(n, k, 3) barycentric weights of each of the (n, 2) points in each of its k triangles
    with (n, k, 2) corners ``a``, ``b``, ``c``."""
    v0, v1 = b - a, c - a
    den = v0[..., 0] * v1[..., 1] - v1[..., 0] * v0[..., 1]
    den = np.where(np.abs(den) > 1e-18, den, np.inf)
    d = p[:, None, :] - a
    w1 = (d[..., 0] * v1[..., 1] - v1[..., 0] * d[..., 1]) / den
    w2 = (v0[..., 0] * d[..., 1] - d[..., 0] * v0[..., 1]) / den
    return np.stack([1.0 - w1 - w2, w1, w2], axis=-1)


def _barycentric_3d(p: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(N, 3) barycentric weights of the (N, 3) points in their (N, 3, 3) triangles' planes."""
    v0, v1, d = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], p - corners[:, 0]
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (d * v0).sum(1), (d * v1).sum(1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-30)
    w1 = (d11 * d20 - d01 * d21) / den
    w2 = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - w1 - w2, w1, w2], axis=1)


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

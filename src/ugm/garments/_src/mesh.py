"""Meshing an outline into a closed double-layer shell, and its template coordinates.

Each layer is triangulated on its own (Shewchuk's Triangle, quality mesh, no extra points on the
boundary), so both layers share the very same seam vertices; opening curves get a vertex copy per
layer. Back faces are flipped so that every face's normal points out of the shell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
import triangle

from ugm.garments._src.outline import BACK, FRONT, Outline, polyline_at, resample

MIN_ANGLE_DEG = 28.0  # Triangle's quality bound; the checked guarantee is >= 20 degrees
MIN_ANGLE_GUARANTEE_DEG = 20.0  # every mesh made has all its angles above this
MAX_AREA_PER_EDGE2 = 0.65  # max triangle area / spacing^2: gives a mean edge close to spacing


@dataclass
class Shell:
    """A meshed outline, in the outline's 2-D frame.

    Attributes:
        xy: (V, 2) float64 flat positions, metres.
        faces: (F, 3) int32, outward normals (front up, back down).
        layer: (V,) int8, FRONT or BACK; seam vertices are BACK with ``on_seam`` True.
        on_seam: (V,) bool, vertex shared by both layers.
        layer_faces: per layer, (F_l, 3) int32 counter-clockwise faces in global ids.
        boundary: per vertex on the boundary, (curve name, arc-length fraction).
        curve_ids: per (curve name, layer), the vertex ids along that curve, first to last.
    """

    xy: np.ndarray
    faces: np.ndarray
    layer: np.ndarray
    on_seam: np.ndarray
    layer_faces: dict[int, np.ndarray]
    boundary: dict[int, tuple[str, float]]
    curve_ids: dict[tuple[str, int], np.ndarray]


def mesh_outline(outline: Outline, spacing: float) -> Shell:
    """Triangulates both layers of ``outline`` with edge length about ``spacing`` metres.

    Where the rim forces a triangle under MIN_ANGLE_GUARANTEE_DEG (Triangle may not add points
    on the shared rim), the outline is meshed again with the other layer meshed first, or with
    the spacing a few per cent off.
    """
    for factor in (1.0, 0.97, 1.03, 0.94, 1.06, 0.91, 1.09):
        for first in (FRONT, BACK):
            shell = _mesh_once(outline, spacing * factor, first=first)
            if _min_angle_deg(shell.xy, shell.faces) >= MIN_ANGLE_GUARANTEE_DEG:
                return shell
    raise RuntimeError(
        f"could not mesh the outline at spacing {spacing:.4f} m with every angle above "
        f"{MIN_ANGLE_GUARANTEE_DEG} degrees"
    )


def _mesh_once(outline: Outline, spacing: float, *, first: int) -> Shell:
    xy: list[np.ndarray] = []
    layer: list[int] = []
    seam: list[bool] = []
    boundary: dict[int, tuple[str, float]] = {}
    corner_ids: dict[tuple[float, float], int] = {}

    def new_vertex(p: np.ndarray, lay: int, on_seam: bool) -> int:
        xy.append(p)
        layer.append(lay)
        seam.append(on_seam)
        return len(xy) - 1

    def corner(p: np.ndarray) -> int:  # curve ends are seam vertices, shared by all
        key = (round(float(p[0]), 9), round(float(p[1]), 9))
        if key not in corner_ids:
            corner_ids[key] = new_vertex(p, BACK, True)
        return corner_ids[key]

    curve_ids: dict[tuple[str, int], np.ndarray] = {}
    for lay in (FRONT, BACK):
        for name in outline.loops[lay]:
            curve = outline.curves[name]
            if not curve.opening and (name, 1 - lay) in curve_ids:  # seam: made once
                curve_ids[name, lay] = curve_ids[name, 1 - lay]
                continue
            # An opening needs an inner vertex, or front and back would share its edge.
            pts, ts = resample(curve, spacing, min_intervals=2 if curve.opening else 1)
            ids = [corner(pts[0])]
            for p, t in zip(pts[1:-1], ts[1:-1], strict=True):
                ids.append(new_vertex(p, lay if curve.opening else BACK, not curve.opening))
                boundary[ids[-1]] = (name, float(t))
            ids.append(corner(pts[-1]))
            boundary.setdefault(ids[0], (name, 0.0))
            boundary.setdefault(ids[-1], (name, 1.0))
            curve_ids[name, lay] = np.asarray(ids, dtype=np.int64)

    layer_faces: dict[int, np.ndarray] = {}
    first_chords: set[tuple[int, int]] = set()
    for lay in (first, 1 - first):
        loop = np.concatenate([curve_ids[name, lay][:-1] for name in outline.loops[lay]])
        rim_xy = np.asarray([xy[i] for i in loop])
        local_xy, local_tris = _triangulate(rim_xy, spacing)
        if lay != first:
            # A chord (an edge joining two rim vertices through the inside, e.g. cutting off a
            # corner) may not appear in both layers, or four faces would share it.
            local_xy, local_tris = _keep_chords_apart(
                rim_xy, spacing, local_xy, local_tris, loop, first_chords
            )
        local_to_global = np.concatenate(
            [loop, [new_vertex(p, lay, False) for p in local_xy[len(loop) :]]]
        ).astype(np.int64)
        layer_faces[lay] = local_to_global[local_tris].astype(np.int32)
        if lay == first:
            first_chords = _chords(local_tris, loop)

    faces = np.concatenate([layer_faces[FRONT], layer_faces[BACK][:, ::-1]]).astype(np.int32)
    return Shell(
        xy=np.asarray(xy, dtype=np.float64),
        faces=faces,
        layer=np.asarray(layer, dtype=np.int8),
        on_seam=np.asarray(seam, dtype=bool),
        layer_faces=layer_faces,
        boundary=boundary,
        curve_ids=curve_ids,
    )


def _triangulate(rim_xy: np.ndarray, spacing: float, *, inner: np.ndarray | None = None):
    """Quality triangulation of the polygon ``rim_xy`` (R, 2), keeping its rim as is.

    Returns:
        xy: (R + I, 2) vertices, the rim first and in order.
        triangles: (T, 3) int counter-clockwise triangles into ``xy``.
    """
    n = len(rim_xy)
    seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    pts = rim_xy if inner is None else np.concatenate([rim_xy, inner])
    tri = triangle.triangulate(
        {"vertices": pts, "segments": seg},
        f"pq{MIN_ANGLE_DEG}Ya{MAX_AREA_PER_EDGE2 * spacing**2:.10f}",
    )
    if len(tri["vertices"]) < n or not np.allclose(tri["vertices"][:n], rim_xy):
        raise RuntimeError("Triangle changed the rim of the outline")
    return tri["vertices"], tri["triangles"]


def _keep_chords_apart(rim_xy, spacing, xy, tris, loop, taken):
    """Meshes a layer again, with a vertex in the middle of each chord it shares with the other
    layer (``taken``), until it shares none."""
    middles: list[np.ndarray] = []
    for _ in range(8):
        shared = _chords(tris, loop) & taken
        if not shared:
            return xy, tris
        local = {int(g): k for k, g in enumerate(loop)}
        middles += [(rim_xy[local[a]] + rim_xy[local[b]]) / 2 for a, b in sorted(shared)]
        xy, tris = _triangulate(rim_xy, spacing, inner=np.asarray(middles))
    raise RuntimeError("could not keep the chords of one layer off the other's")


def _min_angle_deg(xy: np.ndarray, tris: np.ndarray) -> float:
    """Smallest corner angle of (T, 3) triangles over (V, 2) points, degrees."""
    p = xy[tris]  # (T, 3, 2)
    u = np.roll(p, -1, axis=1) - p
    w = np.roll(p, 1, axis=1) - p
    cos = (u * w).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).min())


def _chords(triangles: np.ndarray, loop: np.ndarray) -> set[tuple[int, int]]:
    """Edges joining two non-neighbouring rim vertices, as sorted pairs of global ids.

    Args:
        triangles: (T, 3) local triangles whose first ``len(loop)`` vertices are the rim.
        loop: (R,) global ids of the rim vertices, in loop order.
    """
    n_rim = len(loop)
    edges = np.sort(
        np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1
    )
    a, b = edges[:, 0], edges[:, 1]
    keep = (b < n_rim) & (b - a != 1) & ~((a == 0) & (b == n_rim - 1))
    return {tuple(sorted((int(loop[i]), int(loop[j])))) for i, j in edges[keep]}


def mean_value_laplacian(xy: np.ndarray, faces: np.ndarray) -> scipy.sparse.csr_matrix:
    """(V, V) Floater mean-value Laplacian of a planar triangle mesh: row i holds
    w_ij = (tan(a/2) + tan(b/2)) / |x_i - x_j| for each neighbour j (a, b: the angles at i beside
    edge ij), and -sum_j w_ij on the diagonal. The weights are positive on any mesh, so harmonic
    interpolation with them never leaves the convex hull of its neighbours."""
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, m = faces[:, k], faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]
        eij, eim = xy[j] - xy[i], xy[m] - xy[i]
        lij, lim = np.linalg.norm(eij, axis=1), np.linalg.norm(eim, axis=1)
        cos = np.clip((eij * eim).sum(1) / (lij * lim), -1.0, 1.0)
        half_tan = np.tan(np.arccos(cos) / 2)
        rows += [i, i]
        cols += [j, m]
        vals += [half_tan / lij, half_tan / lim]
    rows, cols, vals = (np.concatenate(a) for a in (rows, cols, vals))
    n = len(xy)
    w = scipy.sparse.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    return w - scipy.sparse.diags(np.asarray(w.sum(axis=1)).ravel())


def harmonic_template(shell: Shell, canonical: Outline) -> np.ndarray:
    """(V, 2) template coordinates of every vertex: each boundary vertex at fraction t of curve
    c goes to fraction t of the canonical garment's curve c; the inside of each layer follows by
    mean-value harmonic interpolation. Seam vertices get the same value from both layers."""
    out = np.zeros((len(shell.xy), 2))
    fixed_ids = np.fromiter(shell.boundary, dtype=np.int64)
    for fid in fixed_ids:
        name, t = shell.boundary[int(fid)]
        out[fid] = polyline_at(canonical.template_curve(name), np.array([t]))[0]
    for lay in (FRONT, BACK):
        ids = np.unique(shell.layer_faces[lay])
        local = {int(g): k for k, g in enumerate(ids)}
        faces = np.vectorize(local.__getitem__)(shell.layer_faces[lay])
        lap = mean_value_laplacian(shell.xy[ids], faces)
        is_fixed = np.isin(ids, fixed_ids)
        free = np.flatnonzero(~is_fixed)
        if len(free) == 0:
            continue
        a = lap[free][:, free].tocsc()
        rhs = -lap[free][:, np.flatnonzero(is_fixed)] @ out[ids[is_fixed]]
        out[ids[free]] = scipy.sparse.linalg.spsolve(a, rhs).reshape(-1, 2)
    return out

"""From a garment mesh in metres to its flat silhouettes, seen from the front.

Cleaning: duplicate vertices merged, degenerate and repeated faces dropped, small debris
(buttons, labels: under ``DEBRIS_AREA`` of the cloth) dropped, and the rest checked to be one
garment that is manifold enough to have a side. Orientation: the garment's thinnest principal
direction is its depth (front to back; the table normal of a flat mesh); its front is the side
whose faces cover less from the front (the front neckline is the deeper one), and the outline
is seen from there. Which way is up within that plane is left to the registration.

A garment laid flat is front over back: each layer is the silhouette of the faces that look
that way, and the garment's outline is the silhouette of all of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ugm.garments._src.read import GarmentImportError

DEBRIS_AREA = 0.02  # share of the cloth area under which a separate piece is dropped
MAX_NON_MANIFOLD = 0.005  # share of edges that may have more than two faces
MIN_OPENING = 0.02  # m: shorter boundary loops (holes between stray triangles) are no opening


@dataclass
class Silhouettes:
    """A garment seen from its front, in metres, x to the right, y up (before the registration
    picks which way is up).

    Attributes:
        outline: (P, 2) counter-clockwise outline of the whole garment (last point not repeated).
        front: the outline of the faces looking to the front, a shapely Polygon.
        openings: boundary loops of the cleaned mesh longer than MIN_OPENING (neck, hem, ...).
        area: cloth area of the cleaned mesh, m^2.
        notes: what cleaning did, for the log.
    """

    outline: np.ndarray
    front: shapely.Polygon
    openings: int
    area: float
    notes: list[str]


def flat_silhouettes(vertices: np.ndarray, faces: np.ndarray, path: Path) -> Silhouettes:
    """Cleans the (V, 3) metres / (F, 3) mesh of ``path`` and draws its silhouettes."""
    import trimesh

    notes: list[str] = []
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    extent = float(np.ptp(vertices, axis=0).max())
    before = len(mesh.vertices)
    mesh.merge_vertices(merge_tex=True, merge_norm=True, digits_vertex=_digits(extent * 1e-5))
    if len(mesh.vertices) < before:
        notes.append(f"merged {before - len(mesh.vertices)} duplicate vertices")
    keep = mesh.nondegenerate_faces(height=extent * 1e-7)
    unique = np.zeros(len(mesh.faces), dtype=bool)
    unique[mesh.unique_faces()] = True
    dropped = int((~(keep & unique)).sum())
    mesh.update_faces(keep & unique)
    mesh.remove_unreferenced_vertices()
    if dropped:
        notes.append(f"dropped {dropped} degenerate or repeated faces")
    if len(mesh.faces) == 0:
        raise GarmentImportError(f"{path}: every face is degenerate (zero area)")

    edges = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    shared = int((counts > 2).sum())
    if shared > MAX_NON_MANIFOLD * len(counts):
        raise GarmentImportError(
            f"{path}: non-manifold beyond repair: {shared} of {len(counts)} edges are shared by "
            f"three faces or more (after merging duplicates), more than "
            f"{100 * MAX_NON_MANIFOLD:g}%; a garment is a surface, each edge on one or two faces"
        )

    pieces = mesh.split(only_watertight=False)
    areas = np.array([p.area for p in pieces])
    kept = [p for p, a in zip(pieces, areas, strict=True) if a >= DEBRIS_AREA * areas.sum()]
    if len(kept) < len(pieces):
        notes.append(f"dropped {len(pieces) - len(kept)} small separate pieces")
    for piece in kept:
        trimesh.repair.fix_winding(piece)
    mesh = trimesh.util.concatenate(kept) if len(kept) > 1 else kept[0]
    centres, normals, face_area = mesh.triangles_center, mesh.face_normals, mesh.area_faces
    centroid = (centres * face_area[:, None]).sum(0) / face_area.sum()
    if ((centres - centroid) * normals).sum(1) @ face_area < 0:  # normals point inwards
        normals = -normals

    depth, right, up = _frame(centres, face_area)
    tris = mesh.vertices[mesh.faces]  # (F, 3, 3)
    flat = np.stack([tris @ right, tris @ up], axis=-1)  # (F, 3, 2) seen from +depth
    toward = normals @ depth
    plus, minus = _silhouette(flat[toward > 0]), _silhouette(flat[toward < 0])
    whole = _silhouette(flat)
    if len(kept) > 1:
        _check_one_garment(kept, depth, right, up, whole, path)
    if min(plus.area, minus.area) > 0.5 * whole.area and minus.area < plus.area - 1e-3 * whole.area:
        # the -depth side covers less: it is the front; look from there (mirror x)
        depth, right = -depth, -right
        flat[..., 0] *= -1
        plus = shapely.transform(minus, lambda p: p * [-1.0, 1.0])
        whole = shapely.transform(whole, lambda p: p * [-1.0, 1.0])
    outline = np.asarray(shapely.geometry.polygon.orient(whole, 1.0).exterior.coords)[:-1]
    return Silhouettes(
        outline=outline,
        front=plus if plus.area > 0.5 * whole.area else whole,
        openings=_openings(mesh),
        area=float(mesh.area),
        notes=notes,
    )


def _digits(tolerance: float) -> int:
    return int(np.clip(np.ceil(-np.log10(tolerance)), 3, 12))


def _frame(centres: np.ndarray, area: np.ndarray) -> tuple[np.ndarray, ...]:
    """Unit depth, right and up directions (a right-handed frame): the principal axes of the
    area-weighted face centres, depth the thinnest."""
    mean = (centres * area[:, None]).sum(0) / area.sum()
    d = centres - mean
    cov = (d * area[:, None]).T @ d / area.sum()
    _, axes = np.linalg.eigh(cov)  # ascending: axes[:, 0] thinnest
    depth, up = axes[:, 0], axes[:, 2]
    return depth, np.cross(up, depth), up


def _silhouette(flat: np.ndarray) -> shapely.Polygon:
    """The largest polygon of the union of (T, 3, 2) triangles, holes filled."""
    if len(flat) == 0:
        return shapely.Polygon()
    size = float(np.ptp(flat.reshape(-1, 2), axis=0).max())
    rings = np.concatenate([flat, flat[:, :1]], axis=1)
    tris = shapely.polygons(rings)
    tris = tris[shapely.area(tris) > (size * 1e-6) ** 2]
    try:
        union = shapely.union_all(tris, grid_size=size * 1e-6)
    except shapely.errors.GEOSException:  # a precision corner case: union at full precision
        union = shapely.union_all(tris).buffer(0)
    close = size * 2e-3  # closes pinholes and hairline cracks between projected triangles
    union = union.buffer(close, join_style="mitre").buffer(-close, join_style="mitre")
    polygons = list(getattr(union, "geoms", [union]))
    best = max(polygons, key=lambda p: p.area)
    return shapely.Polygon(best.exterior).simplify(size * 5e-4)


def _check_one_garment(pieces, depth, right, up, whole, path: Path) -> None:
    """Several large pieces are one garment only if they lie over each other (layers, panels
    sewn in the file as separate meshes); side by side they are several garments."""
    for k, piece in enumerate(pieces):
        tris = piece.vertices[piece.faces]
        own = _silhouette(np.stack([tris @ right, tris @ up], axis=-1))
        others = [p for j, p in enumerate(pieces) if j != k]
        rest = _silhouette(
            np.concatenate(
                [
                    np.stack([p.vertices[p.faces] @ right, p.vertices[p.faces] @ up], -1)
                    for p in others
                ]
            )
        )
        if own.intersection(rest).area < 0.5 * min(own.area, rest.area):
            raise GarmentImportError(
                f"{path}: several garments in one file: it holds {len(pieces)} separate meshes "
                f"of {', '.join(f'{p.area:.3f}' for p in pieces)} m^2 that do not lie over one "
                "another; export one garment per file"
            )


def _openings(mesh) -> int:
    """Boundary loops of the mesh longer than MIN_OPENING."""
    import scipy.sparse
    import scipy.sparse.csgraph

    edges = np.sort(mesh.edges, axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    rim = unique[counts == 1]
    if len(rim) == 0:
        return 0
    n = len(mesh.vertices)
    graph = scipy.sparse.coo_matrix((np.ones(len(rim)), (rim[:, 0], rim[:, 1])), shape=(n, n))
    _, label = scipy.sparse.csgraph.connected_components(graph, directed=False)
    length = np.linalg.norm(mesh.vertices[rim[:, 0]] - mesh.vertices[rim[:, 1]], axis=1)
    per_loop = np.bincount(label[rim[:, 0]], weights=length)
    return int((per_loop > MIN_OPENING).sum())

"""Newton's topological self-contact filter (``topological_contact_filter_threshold=2``), built
with sparse matrix products instead of Newton's per-vertex and per-edge Python loops.

Newton (1.8) excludes from self-contact the pairs that are neighbours in the mesh: a vertex and
the triangles of its one-ring neighbours (not its own triangles, which the detection skips
anyway), and an edge and the edges touching its endpoints' one-ring neighbours (not the edges at
its own endpoints). Built in Python loops over every vertex and edge, those lists took 72% of a
``GarmentSim`` build (6.9 of 9.5 s for 8 default tops, 2-core CPU); here they are the same lists,
sorted, from three products of incidence matrices.

Each list comes from one product whose entry (row, column) counts how the two meet: 1 for each
vertex of the column's element that neighbours the row's vertex (or the row edge's endpoints),
``_OWN`` for each vertex they share. An entry in [1, ``_OWN``) is then a neighbours' element that
is not the row's own; the kept entries are sorted by a transposition (a counting sort), not by
elementwise comparisons of sparse matrices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["n_ring_contact_filters"]

_OWN = 4  # above the most neighbour vertices an element has (3 of a triangle, 2 of an edge)
# the counts are int8 (faster products): at most 2 + 2 * _OWN = 10, an edge with itself


def _incidence(elements: np.ndarray, vertex_count: int) -> sp.csr_matrix:
    """(N, V) int8 matrix, 1 where element ``n`` of ``elements`` (N, k) has vertex ``v``."""
    count, k = elements.shape
    rows = np.repeat(np.arange(count), k)
    data = np.ones(count * k, dtype=np.int8)
    return sp.csr_matrix((data, (rows, elements.ravel())), (count, vertex_count))


def _ring(edges: np.ndarray, vertex_count: int) -> sp.csr_matrix:
    """(V, V) int8: 1 between one-ring neighbours (vertices sharing an edge of ``edges``,
    (E, 2)), ``_OWN`` on the diagonal."""
    pairs = np.concatenate([edges, edges[:, ::-1]])
    data = np.ones(len(pairs), dtype=np.int8)
    ring = sp.csr_matrix((data, (pairs[:, 0], pairs[:, 1])), (vertex_count, vertex_count))
    ring.data[:] = 1  # an edge listed twice is still one neighbour
    return (ring + sp.identity(vertex_count, dtype=np.int8, format="csr") * _OWN).tocsr()


def _neighbour_entries_transposed(counts: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """The entries of ``counts`` (R, C) in [1, _OWN), transposed: (flat sorted row ids of every
    column, column offsets (C + 1,)), int32."""
    counts.data = ((counts.data >= 1) & (counts.data < _OWN)).view(np.int8)
    kept = counts.tocsc()  # a counting sort: every column's row ids ascending
    kept.eliminate_zeros()
    return kept.indices.astype(np.int32, copy=False), kept.indptr.astype(np.int32, copy=False)


def n_ring_contact_filters(
    edge_endpoints: np.ndarray, tri_indices: np.ndarray, particle_count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The vertex-triangle and edge-edge filter lists of Newton's ring threshold 2.

    Args:
        edge_endpoints: (E, 2) int, the two vertices of every edge (Newton's
            ``edge_indices[:, 2:4]``).
        tri_indices: (T, 3) int, every triangle's vertices.
        particle_count: number of vertices.

    Returns:
        ``(vertex_triangle_list, vertex_triangle_offsets, edge_edge_list, edge_edge_offsets)``:
        CSR int32 arrays, row ``v`` (or ``e``) listing the triangles (edges) it never collides
        with, as ``TriMeshCollisionDetector.set_collision_filter_list`` takes them.
    """
    edges = np.asarray(edge_endpoints, dtype=np.int64)
    tris = np.asarray(tri_indices, dtype=np.int64)
    ring = _ring(edges, particle_count)
    edge_vertex = _incidence(edges, particle_count)
    # (T, P): how many of the triangle's vertices are the vertex's neighbours, + _OWN if its own
    tri_counts = _incidence(tris, particle_count) @ ring
    # (E, P): 1 for a neighbour of either endpoint, _OWN for an endpoint
    near = edge_vertex @ ring
    near.data = np.where(near.data >= _OWN, _OWN, 1).astype(np.int8)
    # (E, E), symmetric: the other edge's endpoints among the neighbours, + _OWN per shared one
    edge_counts = near @ edge_vertex.T
    return (
        *_neighbour_entries_transposed(tri_counts),
        *_neighbour_entries_transposed(edge_counts),
    )

"""Newton's topological self-contact filter (``topological_contact_filter_threshold=2``), built
with sparse matrix products instead of Newton's per-vertex and per-edge Python loops.

Newton (1.8) excludes from self-contact the pairs that are neighbours in the mesh: a vertex and
the triangles of its one-ring neighbours (not its own triangles, which the detection skips
anyway), and an edge and the edges touching its endpoints' one-ring neighbours (not the edges at
its own endpoints). Built in Python loops over every vertex and edge, those lists took 72% of a
``GarmentSim`` build (6.9 of 9.5 s for 8 default tops, 2-core CPU); here they are the same lists,
sorted, from a few products of incidence matrices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["n_ring_contact_filters"]


def _csr_lists(matrix: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """A boolean sparse matrix as (flat sorted column ids, row offsets), int32."""
    matrix = matrix.tocsr()
    matrix.eliminate_zeros()
    matrix.sort_indices()
    return matrix.indices.astype(np.int32), matrix.indptr.astype(np.int32)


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
    E, T, P = len(edges), len(tris), particle_count
    ones = lambda n: np.ones(n, dtype=np.int32)  # noqa: E731
    # incidence: edge x vertex (E, P), vertex x triangle (P, T); adjacency vertex x vertex (P, P)
    edge_vertex = sp.csr_matrix((ones(2 * E), (np.repeat(np.arange(E), 2), edges.ravel())), (E, P))
    vertex_tri = sp.csr_matrix((ones(3 * T), (tris.ravel(), np.repeat(np.arange(T), 3))), (P, T))
    adjacency = (edge_vertex.T @ edge_vertex).tocsr()
    adjacency.setdiag(0)  # one-ring neighbours, without the vertex itself
    adjacency = (adjacency > 0).astype(np.int32)

    # a vertex: the triangles of its neighbours, less its own
    near_tris = (adjacency @ vertex_tri) > 0
    vertex_triangle = near_tris.astype(np.int8) - near_tris.multiply(vertex_tri > 0)

    # an edge: the edges at its endpoints' neighbours (the endpoints excluded), less its own
    endpoints = edge_vertex > 0
    neighbours = (edge_vertex @ adjacency) > 0
    neighbours = neighbours.astype(np.int8) - neighbours.multiply(endpoints)
    near_edges = (neighbours.astype(np.int32) @ edge_vertex.T) > 0
    own_edges = (edge_vertex @ edge_vertex.T) > 0
    edge_edge = near_edges.astype(np.int8) - near_edges.multiply(own_edges)

    return (*_csr_lists(vertex_triangle > 0), *_csr_lists(edge_edge > 0))

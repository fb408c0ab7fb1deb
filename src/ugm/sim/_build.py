"""A ``ModelBuilder`` that builds a garment's world as Newton 1.8's does, only faster.

Two parts of Newton's per-world build are replaced by numpy with the same outputs, element for
element (``tests/test_sim.py::test_fast_build_is_newtons_build`` compares the finalized models):

- the bending edges of ``add_cloth_mesh``: Newton's ``MeshAdjacency`` walks every triangle side
  in a Python loop (3.3 s of a 64-top build, cProfile, 2-core CPU);
- the particle graph of ``color``: Newton drops duplicate graph edges with ``np.unique`` over
  rows, a sort of row records (4.3 s of a 64-top build); here each edge is one int64 key,
  ``i * P + j``, whose sorted order is the rows' lexicographic order. The graph goes to
  Newton's own colouring (``newton.utils.color_graph``) with its default settings, so the
  colours are Newton's.
"""

from __future__ import annotations

import warnings

import newton
import numpy as np
import warp as wp

__all__ = ["ClothBuilder", "cloth_edges", "particle_graph_edges"]


def cloth_edges(tri_indices: np.ndarray) -> np.ndarray:
    """The bending edges of a triangle mesh, as Newton's ``MeshAdjacency`` numbers them.

    Triangle ``t``'s side ``s`` runs from its corner ``s`` to corner ``s + 1`` (mod 3),
    opposite corner ``s + 2``. An edge's row is ``[o0, o1, v0, v1]``: ``v0, v1`` and ``o0`` from
    the first side (in triangle order) on it, ``o1`` the opposite corner of the second side
    (-1 on the boundary). Edges are numbered in the order their first sides appear.

    Args:
        tri_indices: (T, 3) int, the triangles' vertex ids.

    Returns:
        (E, 4) int32 edge rows.
    """
    tris = np.asarray(tri_indices, dtype=np.int64).reshape(-1, 3)
    if len(tris) == 0:
        return np.empty((0, 4), dtype=np.int32)
    # (3T,) the sides in triangle order, side 3 t + s of triangle t
    start = tris.reshape(-1)
    end = np.roll(tris, -1, axis=1).reshape(-1)
    opposite = np.roll(tris, -2, axis=1).reshape(-1)
    stride = int(tris.max()) + 1
    keys = np.minimum(start, end) * stride + np.maximum(start, end)
    _, first_side, side_key = np.unique(keys, return_index=True, return_inverse=True)
    # number the edges in the order of their first sides
    order = np.argsort(first_side)
    edge_of_key = np.empty(len(order), dtype=np.int64)
    edge_of_key[order] = np.arange(len(order))
    side_edge = edge_of_key[side_key]  # (3T,) the edge of every side
    first_side = first_side[order]  # (E,) every edge's first side

    edges = np.full((len(order), 4), -1, dtype=np.int32)
    edges[:, 0] = opposite[first_side]
    edges[:, 2] = start[first_side]
    edges[:, 3] = end[first_side]
    nth_side = _occurrence(side_edge)  # 0 for an edge's first side, 1 its second, ...
    second = nth_side == 1
    edges[side_edge[second], 1] = opposite[second]
    if nth_side.max() > 1:
        warnings.warn("Detected non-manifold edge", newton.NewtonWarning, stacklevel=2)
    return edges


def _occurrence(labels: np.ndarray) -> np.ndarray:
    """(N,) for each entry of ``labels`` ((N,) int), how many earlier entries share its label."""
    by_label = np.argsort(labels, kind="stable")
    sorted_labels = labels[by_label]
    group_start = np.searchsorted(sorted_labels, sorted_labels, side="left")
    counts = np.empty(len(labels), dtype=np.int64)
    counts[by_label] = np.arange(len(labels)) - group_start
    return counts


def particle_graph_edges(
    particle_count: int,
    tri_indices: np.ndarray,
    bending_edges: np.ndarray | None = None,
) -> np.ndarray:
    """The edges of Newton's particle colouring graph (``construct_particle_graph``).

    Two particles are joined when they share an active triangle or, with ``bending_edges``, an
    active bending edge's four vertices (-1 skipped).

    Args:
        particle_count: P, the number of particles (every id is below it).
        tri_indices: (T, 3) int, the active triangles.
        bending_edges: (E, 4) int ``[o0, o1, v0, v1]`` rows of the active bending edges, or
            ``None`` to leave bending out.

    Returns:
        (G, 2) int32 rows ``[i, j]``, ``i < j``, each pair once, sorted by ``i`` then ``j``.
    """
    corner_pairs = [(0, 1), (0, 2), (1, 2)]
    pairs = [np.asarray(tri_indices, dtype=np.int64)[:, pair] for pair in corner_pairs]
    if bending_edges is not None:
        bend = np.asarray(bending_edges, dtype=np.int64)
        for a in range(4):
            for b in range(a + 1, 4):
                pair = bend[:, [a, b]]
                pairs.append(pair[(pair >= 0).all(axis=1)])
    pairs = np.concatenate(pairs)
    low, high = pairs.min(axis=1), pairs.max(axis=1)
    keys = np.unique(low * particle_count + high)
    return np.stack([keys // particle_count, keys % particle_count], axis=1).astype(np.int32)


class ClothBuilder(newton.ModelBuilder):
    """Newton's ``ModelBuilder`` with its cloth bending edges and its particle colouring
    computed in numpy (same results). For cloth only: :meth:`color` colours no rigid bodies."""

    def _add_soft_mesh_edges_from_triangles(
        self, start_tri: int, end_tri: int, *, edge_ke=None, edge_kd=None, custom_attributes=None
    ) -> range:
        """Newton's hook in ``add_cloth_mesh``: bending edges (``edge_ke``, ``edge_kd``
        floats) for triangles ``start_tri`` to ``end_tri``, from :func:`cloth_edges`."""
        edge_start = len(self.edge_indices)
        edges = cloth_edges(np.asarray(self.tri_indices[start_tri:end_tri], dtype=np.int32))
        if len(edges):
            self.add_edges(
                edges[:, 0],
                edges[:, 1],
                edges[:, 2],
                edges[:, 3],
                edge_ke=self._expand_edge_parameter(edge_ke, len(edges)),
                edge_kd=self._expand_edge_parameter(edge_kd, len(edges)),
                custom_attributes=custom_attributes,
            )
        return range(edge_start, len(self.edge_indices))

    def color(self, include_bending: bool = False) -> None:
        """``ModelBuilder.color`` with its defaults (balanced MCS colouring): sets
        ``particle_color_groups``, a list of int arrays of particle ids, one per colour.

        Args:
            include_bending: join the four vertices of every bending edge in the graph.
        """
        if self.body_count:
            raise ValueError("ClothBuilder.color colours particles only; use ModelBuilder")
        if self.particle_count == 0:
            return
        # active elements, as Newton's: a non-zero Lame parameter, a non-zero bending stiffness
        tris = np.array(self.tri_indices, dtype=np.int32).reshape(-1, 3)
        if len(tris):
            materials = np.array(self.tri_materials)  # (T, 5) ke, ka, kd, drag, lift
            tris = tris[(materials[:, 0] != 0.0) | (materials[:, 1] != 0.0)]
        bending = None
        if include_bending and self.edge_indices:
            bending = np.array(self.edge_indices, dtype=np.int32)
            props = np.array(self.edge_bending_properties)
            bending = bending[(props[:, 0] != 0.0) | (props[:, 1] != 0.0)]
        graph = particle_graph_edges(self.particle_count, tris, bending)
        if len(graph) == 0:
            self.particle_color_groups = [np.arange(self.particle_count, dtype=int)]
            return
        self.particle_color_groups = newton.utils.color_graph(
            self.particle_count, wp.array(graph, dtype=int, device="cpu")
        )

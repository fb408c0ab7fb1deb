"""Newton's ``SolverVBD`` with a choice of when its penetration-free truncation runs.

Newton (1.8) truncates every particle's accumulated displacement against the division planes
of every self-contact pair after each colour's solve: ``iterations x colours`` passes over all
contacts per substep, each computing every pair's separating plane. Each pass leaves a state
in which every detected pair is still separated by a plane, whatever ran before it, so fewer
passes keep the same guarantee at the points where they run:

- ``"colour"``: Newton's own schedule (a full pass after every colour);
- ``"own_colour"``: after every colour, but only the pairs with a vertex of that colour (the
  others' vertices did not move since the previous pass, which left them separated; a
  particle truncated further only moves back along its own displacement, towards its
  reference, staying in every half-space it was in): the same states as Newton's guarantee,
  about half the plane computations;
- ``"iteration"``: one full pass at the end of every iteration; the colours in between only
  clamp to the isotropic motion bound (so nothing leaves the detection radius) and publish
  their positions to the next colour. Within an iteration a colour may see an earlier
  colour's positions before their truncation.
"""

from __future__ import annotations

import newton
import warp as wp
from newton._src.geometry.tri_mesh_collision import (
    TriMeshCollisionInfo,
    get_edge_colliding_edges_count,
    get_vertex_colliding_triangles_count,
)
from newton._src.solvers.vbd.particle_vbd_kernels import (
    NUM_THREADS_PER_COLLISION_PRIMITIVE,
    apply_truncation_ts,
    create_edge_edge_division_plane_closest_pt,
    create_vertex_triangle_division_plane_closest_pt,
)
from newton._src.solvers.vbd.rigid_vbd_kernels import planar_truncation_t

from ugm.sim._contact_filter import n_ring_contact_filters

__all__ = ["TRUNCATION_SCHEDULES", "TruncatingVBD"]

TRUNCATION_SCHEDULES = ("colour", "own_colour", "iteration")


@wp.func
def _cut(
    i: int,
    p: wp.vec3,
    delta: wp.vec3,
    n: wp.vec3,
    d: wp.vec3,
    gamma: float,
    eps: float,
    truncation_t_out: wp.array[float],
):
    """Particle ``i`` (at ``p``, moving by ``delta``) kept on the ``n`` side of the plane."""
    t = planar_truncation_t(p, delta, n, d, gamma, eps)
    if t < 1.0:
        wp.atomic_min(truncation_t_out, i, t)


@wp.kernel
def _truncate_own_colour(
    pos: wp.array[wp.vec3],
    displacement_in: wp.array[wp.vec3],
    tri_indices: wp.array2d[wp.int32],
    edge_indices: wp.array2d[wp.int32],
    collision_info: TriMeshCollisionInfo,
    gamma: float,
    particle_colors: wp.array[int],
    color: int,
    truncation_t_out: wp.array[float],
):
    """Newton's ``apply_planar_truncation_parallel_by_collision`` for the pairs with a vertex of
    colour ``color`` (the others are skipped before their plane is computed)."""
    t_id = wp.tid()
    primitive_id = t_id // NUM_THREADS_PER_COLLISION_PRIMITIVE
    counter = t_id % NUM_THREADS_PER_COLLISION_PRIMITIVE

    if primitive_id < collision_info.edge_colliding_edges_buffer_sizes.shape[0]:
        e1 = primitive_id
        offset = collision_info.edge_colliding_edges_offsets[primitive_id]
        count = get_edge_colliding_edges_count(collision_info, primitive_id)
        while counter < count:
            e2 = collision_info.edge_colliding_edges[2 * (offset + counter) + 1]
            if e2 != -1:
                a0, a1 = edge_indices[e1, 2], edge_indices[e1, 3]
                b0, b1 = edge_indices[e2, 2], edge_indices[e2, 3]
                if (
                    particle_colors[a0] == color
                    or particle_colors[a1] == color
                    or particle_colors[b0] == color
                    or particle_colors[b1] == color
                ):
                    pa0, pa1, pb0, pb1 = pos[a0], pos[a1], pos[b0], pos[b1]
                    da0, da1 = displacement_in[a0], displacement_in[a1]
                    db0, db1 = displacement_in[b0], displacement_in[b1]
                    valid, n, d, eps = create_edge_edge_division_plane_closest_pt(
                        pa0, da0, pa1, da1, pb0, db0, pb1, db1
                    )
                    if valid:
                        _cut(a0, pa0, da0, n, d, gamma, eps, truncation_t_out)
                        _cut(a1, pa1, da1, n, d, gamma, eps, truncation_t_out)
                        _cut(b0, pb0, db0, -n, d, gamma, eps, truncation_t_out)
                        _cut(b1, pb1, db1, -n, d, gamma, eps, truncation_t_out)
            counter += NUM_THREADS_PER_COLLISION_PRIMITIVE

    counter = t_id % NUM_THREADS_PER_COLLISION_PRIMITIVE
    if primitive_id < collision_info.vertex_colliding_triangles_buffer_sizes.shape[0]:
        v = primitive_id
        offset = collision_info.vertex_colliding_triangles_offsets[primitive_id]
        count = get_vertex_colliding_triangles_count(collision_info, primitive_id)
        while counter < count:
            tri = collision_info.vertex_colliding_triangles[(offset + counter) * 2 + 1]
            if tri != -1:
                ta, tb, tc = tri_indices[tri, 0], tri_indices[tri, 1], tri_indices[tri, 2]
                if (
                    particle_colors[v] == color
                    or particle_colors[ta] == color
                    or particle_colors[tb] == color
                    or particle_colors[tc] == color
                ):
                    pv, dv = pos[v], displacement_in[v]
                    p1, p2, p3 = pos[ta], pos[tb], pos[tc]
                    d1, d2, d3 = displacement_in[ta], displacement_in[tb], displacement_in[tc]
                    valid, n, d, eps = create_vertex_triangle_division_plane_closest_pt(
                        pv, dv, p1, d1, p2, d2, p3, d3
                    )
                    if valid:
                        _cut(v, pv, dv, n, d, gamma, eps, truncation_t_out)
                        _cut(ta, p1, d1, -n, d, gamma, eps, truncation_t_out)
                        _cut(tb, p2, d2, -n, d, gamma, eps, truncation_t_out)
                        _cut(tc, p3, d3, -n, d, gamma, eps, truncation_t_out)
            counter += NUM_THREADS_PER_COLLISION_PRIMITIVE


class TruncatingVBD(newton.solvers.SolverVBD):
    """``SolverVBD`` whose self-contact truncation runs on ``truncation`` (one of
    ``TRUNCATION_SCHEDULES``, see the module docstring); other arguments are SolverVBD's."""

    def __init__(self, model, *, truncation: str = "colour", **kwargs):
        if truncation not in TRUNCATION_SCHEDULES:
            raise ValueError(
                f"truncation={truncation!r}: valid are {', '.join(TRUNCATION_SCHEDULES)}"
            )
        # Newton's ring-2 contact filter, built here with sparse products (its own Python loops
        # were most of a build): the detector is made without one, then given these lists.
        self_contact = kwargs.get("particle_enable_self_contact", False)  # Newton's default
        ring_filter = (
            self_contact and kwargs.get("particle_topological_contact_filter_threshold", 2) == 2
        )
        if ring_filter:
            kwargs["particle_topological_contact_filter_threshold"] = 0
        super().__init__(model, **kwargs)
        if ring_filter:
            self._set_ring_filter(kwargs.get("collision_pipeline"))
        self.truncation = truncation
        self._color = -1  # the colour whose solve just ran; -1 outside the colour loop
        self._ones = wp.ones(model.particle_count, dtype=float, device=self.device)

    def _set_ring_filter(self, pipeline) -> None:
        detector = (
            pipeline._ensure_soft_self_contact_detector()
            if pipeline is not None
            else self.trimesh_collision_detector
        )
        lists = n_ring_contact_filters(
            self.model.edge_indices.numpy()[:, 2:4],
            self.model.tri_indices.numpy(),
            self.model.particle_count,
        )
        detector.set_collision_filter_list(
            *(wp.array(a, dtype=wp.int32, device=self.device) for a in lists)
        )

    def _solve_particle_iteration(self, state_in, state_out, contacts, dt):
        self._color = 0
        try:
            super()._solve_particle_iteration(state_in, state_out, contacts, dt)
        finally:
            self._color = -1

    def _penetration_free_truncation(self, state, contacts):
        color, colors = self._color, len(self.model.particle_color_groups)
        if color >= 0:
            self._color += 1
        if (
            self.truncation == "colour"
            or color < 0
            or not self.particle_enable_self_contact
            or self.rigid_soft_enable_dat
        ):
            return super()._penetration_free_truncation(state, contacts)
        bound = self._self_contact_query_radius * self.dat_conservative_bound_relaxation * 0.5
        if self.truncation == "iteration":
            if color < colors - 1:  # publish, clamped to the isotropic bound
                self._apply(self._ones, bound, state)
                return None
            return super()._penetration_free_truncation(state, contacts)
        self.truncation_ts.fill_(1.0)
        wp.launch(
            _truncate_own_colour,
            dim=self.particle_self_contact_evaluation_kernel_launch_size,
            inputs=[
                self.pos_prev_collision_detection,
                self.particle_displacements,
                self.model.tri_indices,
                self.model.edge_indices,
                self.trimesh_collision_info,
                self.dat_conservative_bound_relaxation,
                self.model.particle_colors,
                color,
            ],
            outputs=[self.truncation_ts],
            device=self.device,
        )
        self._apply(self.truncation_ts, bound, state)
        return None

    def _apply(self, ts, bound: float, state) -> None:
        wp.launch(
            apply_truncation_ts,
            dim=self.model.particle_count,
            inputs=[self.pos_prev_collision_detection, self.particle_displacements, ts, bound],
            outputs=[self.particle_displacements, state.particle_q],
            device=self.device,
        )

"""Newton's ``SolverVBD`` with self-contact on per-colour contact lists and a choice of when its
penetration-free truncation runs.

Newton (1.8) evaluates self-contact by walking every detected pair of the scene in every
colour's launch (``iterations x colours`` scans per substep), and truncates every particle's
accumulated displacement against the division planes of every pair after each colour's
solve. Here the pairs are sorted by colour after each detection (``ugm.sim._self_contact``),
so a colour's force launch walks only the pairs with a vertex of that colour: the same forces
(up to the order of floating-point sums), a fraction of the work. ``contact_lists=False``
keeps Newton's own kernels, for comparison.

Each truncation pass leaves a state in which every detected pair is still separated by a
plane, whatever ran before it, so fewer passes keep the same guarantee at the points where
they run:

- ``"colour"``: Newton's own schedule (a full pass after every colour);
- ``"own_colour"``: after every colour, but only the pairs with a vertex of that colour (the
  others' vertices did not move since the previous pass, which left them separated; a
  particle truncated further only moves back along its own displacement, towards its
  reference, staying in every half-space it was in): the same guarantee, a pair's plane
  computed in at most 4 of the colours instead of all;
- ``"iteration"``: one full pass at the end of every iteration; the colours in between only
  clamp to the isotropic motion bound (so nothing leaves the detection radius) and publish
  their positions to the next colour. Within an iteration a colour may see an earlier
  colour's positions before their truncation.

With ``redetect_fraction`` (Newton's ``ITERATIONS`` schedule) a detection due before an
iteration runs only where some particle's step since the last detection is longer than that
share of the truncation's isotropic bound (``wp.capture_if`` on a flag one launch sets). A
skipped detection keeps the reference and the pairs of the last one, as between any two of
Newton's detections: every particle stays within the bound of where it was detected, so a
pair farther apart than the query radius there cannot meet.
"""

from __future__ import annotations

import functools

import newton
import warp as wp
from newton._src.geometry.soft_contacts_mesh import _make_soft_contact_filter_data
from newton._src.solvers.vbd.particle_vbd_kernels import (
    TILE_SIZE_TRI_MESH_ELASTICITY_SOLVE,
    apply_truncation_ts,
    scatter_particle_body_contact_force_and_hessian,
    solve_elasticity,
)

from ugm.sim._contact_filter import n_ring_contact_filters
from ugm.sim._self_contact import (
    ColourContactLists,
    accumulate_listed_self_contact,
)

__all__ = ["TRUNCATION_SCHEDULES", "TruncatingVBD"]

TRUNCATION_SCHEDULES = ("colour", "own_colour", "iteration")


@wp.kernel
def _flag_moved_beyond(
    displacements: wp.array(dtype=wp.vec3),  # (P,) step since the last detection, sim units
    limit_squared: float,
    moved: wp.array(dtype=wp.int32),  # (1,) set to 1 where a step is longer than the limit
):
    particle = wp.tid()
    step = displacements[particle]
    if wp.dot(step, step) > limit_squared:
        moved[0] = 1


@wp.kernel
def _count_detection(detections: wp.array(dtype=wp.int32)):
    detections[0] = detections[0] + 1


class TruncatingVBD(newton.solvers.SolverVBD):
    """``SolverVBD`` whose self-contact runs on per-colour contact lists (``contact_lists``) and
    whose truncation runs on ``truncation`` (one of ``TRUNCATION_SCHEDULES``; see the module
    docstring), each truncation after ``projection_passes`` pushes of the crossing steps back
    along the planes' normals (``ColourContactLists.truncate``; 0: Newton's scale alone),
    and with ``floor_z`` (sim units) the table's plane at that height truncated against too;
    with ``friction_load_cap`` (sim force units per unit of mass, e.g. 3 x gravity) each
    self-contact's friction uses a normal force of at most that times its vertex's mass
    (``ugm.sim._self_contact._friction_mu``; needs the listed force launch); with
    ``redetect_fraction`` (0 < x < 1, Newton's ``ITERATIONS`` self-contact schedule) the
    detections before iterations run only where a particle has used more than that share of
    its motion budget (see the module docstring); other arguments are SolverVBD's.

    ``detections`` ((1,) int32) counts the self-contact detections run."""

    def __init__(
        self,
        model,
        *,
        truncation: str = "colour",
        contact_lists: bool = True,
        projection_passes: int = 0,
        floor_z: float | None = None,
        friction_load_cap: float | None = None,
        redetect_fraction: float | None = None,
        **kwargs,
    ):
        if truncation not in TRUNCATION_SCHEDULES:
            raise ValueError(
                f"truncation={truncation!r}: valid are {', '.join(TRUNCATION_SCHEDULES)}"
            )
        if projection_passes < 0:
            raise ValueError(f"projection_passes={projection_passes!r} must be >= 0")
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
        self.projection_passes = projection_passes
        self.floor_z = floor_z
        self._color = -1  # the colour whose solve just ran; -1 outside the colour loop
        self._ones = wp.ones(model.particle_count, dtype=float, device=self.device)
        self.contact_lists = (
            ColourContactLists(
                self.trimesh_collision_info,
                model.particle_colors,
                len(model.particle_color_groups),
                device=self.device,
            )
            if self.particle_enable_self_contact
            and (
                contact_lists
                or truncation != "colour"
                or projection_passes > 0
                or floor_z is not None
            )
            else None
        )
        # Newton's iteration with the listed self-contact launch covers what a garment scene
        # uses (cloth, shape contacts, kinematic particles); anything else runs Newton's own.
        self._listed_forces = (
            contact_lists
            and self.particle_enable_self_contact
            and model.attachment_particle_body_count == 0
            and model.spring_count == 0
            and not self._particle_contact_use_gather
            and not self.integrate_with_external_rigid_solver
        )
        if not self.particle_enable_self_contact:
            friction_load_cap = None  # no cloth-cloth contact, nothing to cap
        if friction_load_cap is not None and not (self._listed_forces and friction_load_cap >= 0):
            raise ValueError(
                f"friction_load_cap={friction_load_cap!r} needs self-contact on its contact "
                "lists (contact_lists=True, a garment scene) and a value >= 0"
            )
        self.friction_load_cap = -1.0 if friction_load_cap is None else friction_load_cap
        if redetect_fraction is not None and not (
            0 < redetect_fraction < 1
            and self._resolve_self_contact_schedule()[0]
            == newton.solvers.SolverBase.CollisionFrequencyType.ITERATIONS
        ):
            raise ValueError(
                f"redetect_fraction={redetect_fraction!r} must be in (0, 1) and needs the "
                "ITERATIONS self-contact schedule"
            )
        self.redetect_fraction = redetect_fraction
        self._moved = wp.zeros(1, dtype=wp.int32, device=self.device)
        self.detections = wp.zeros(1, dtype=wp.int32, device=self.device)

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

    def _collision_detection_penetration_free(self, current_state, **kwargs):
        super()._collision_detection_penetration_free(current_state, **kwargs)
        wp.launch(_count_detection, dim=1, inputs=[self.detections], device=self.device)
        if self.contact_lists is not None:
            self.contact_lists.build(
                current_state.particle_q, self.model.tri_indices, self.model.edge_indices
            )

    @property
    def _motion_bound(self) -> float:
        """How far a particle may move from where it was last detected (the truncation's
        isotropic bound, 0.425 x the query radius with Newton's relaxation), sim units."""
        return self._self_contact_query_radius * self.dat_conservative_bound_relaxation * 0.5

    def _mid_step_detection(self, state_in, state_out, contacts, dt, *, rigid_due, soft_due, **kw):
        if not (soft_due and self.redetect_fraction is not None):
            return super()._mid_step_detection(
                state_in, state_out, contacts, dt, rigid_due=rigid_due, soft_due=soft_due, **kw
            )
        if rigid_due:  # the table's and rack's contacts, unconditionally
            super()._mid_step_detection(
                state_in, state_out, contacts, dt, rigid_due=True, soft_due=False, **kw
            )
        self._moved.zero_()
        wp.launch(
            _flag_moved_beyond,
            dim=self.model.particle_count,
            inputs=[
                self.particle_displacements,
                (self.redetect_fraction * self._motion_bound) ** 2,
            ],
            outputs=[self._moved],
            device=self.device,
        )
        detect = functools.partial(
            super()._mid_step_detection,
            state_in,
            state_out,
            contacts,
            dt,
            rigid_due=False,
            soft_due=True,
            **kw,
        )
        wp.capture_if(self._moved, on_true=detect)
        return None

    def _solve_particle_iteration(self, state_in, state_out, contacts, dt):
        self._color = 0
        try:
            if self._listed_forces and self.model.particle_count > 0:
                self._listed_iteration(state_in, state_out, contacts, dt)
            else:
                super()._solve_particle_iteration(state_in, state_out, contacts, dt)
        finally:
            self._color = -1

    def _listed_iteration(self, state_in, state_out, contacts, dt):
        """Newton 1.8's ``_solve_particle_iteration`` for a garment scene, its self-contact
        launch walking the colour's own contacts."""
        model, lists = self.model, self.contact_lists
        body_q = state_in.body_q
        body_q_prev = self.body_q_prev if model.body_count > 0 else None
        contact_filter = (
            _make_soft_contact_filter_data(model, contacts, state_in.particle_q, body_q)
            if contacts is not None
            else None
        )
        self.particle_forces.zero_()
        self.particle_hessians.zero_()
        for color, particles in enumerate(model.particle_color_groups):
            if contacts is not None and contacts.soft_contact_max > 0:  # tables, racks
                wp.launch(
                    scatter_particle_body_contact_force_and_hessian,
                    dim=self._particle_contact_worker_count,
                    inputs=[
                        dt,
                        color,
                        self.particle_q_prev,
                        state_in.particle_q,
                        model.particle_colors,
                        self.friction_epsilon,
                        self.rigid_soft_contact_use_log_barrier,
                        model.particle_radius,
                        contacts.soft_contact_indices,
                        contacts.soft_contact_count,
                        contact_filter,
                        contacts.soft_contact_max,
                        self._particle_contact_worker_count,
                        self.body_particle_contact_penalty_k,
                        self.body_particle_contact_material_kd,
                        self.body_particle_contact_material_mu,
                        model.shape_body,
                        body_q,
                        body_q_prev,
                        state_in.body_qd,
                        model.body_com,
                        contacts.soft_contact_shape,
                        contacts.soft_contact_body_pos,
                        contacts.soft_contact_body_vel,
                        contacts.soft_contact_normal,
                        model.shape_margin,
                        contacts.soft_contact_barycentric,
                    ],
                    outputs=[self.particle_forces, self.particle_hessians],
                    device=self.device,
                )
            wp.launch(
                accumulate_listed_self_contact,
                dim=lists.workers,
                inputs=[
                    dt,
                    color,
                    lists.workers,
                    self.particle_q_prev,
                    state_in.particle_q,
                    model.particle_colors,
                    model.tri_indices,
                    model.edge_indices,
                    self.trimesh_collision_info,
                    lists.buckets,
                    self.particle_self_contact_margin,
                    model.soft_contact_ke,
                    model.soft_contact_kd,
                    model.soft_contact_mu,
                    self.friction_epsilon,
                    self._self_contact_edge_edge_parallel_epsilon,
                    model.particle_mass,
                    self.friction_load_cap,
                ],
                outputs=[self.particle_forces, self.particle_hessians],
                device=self.device,
            )
            elasticity = [
                dt,
                particles,
                self.particle_q_prev,
                state_in.particle_q,
                model.particle_mass,
                self.inertia,
                model.particle_flags,
                model.tri_indices,
                model.tri_poses,
                model.tri_materials,
                model.tri_areas,
                model.edge_indices,
                model.edge_rest_angle,
                model.edge_rest_length,
                model.edge_bending_properties,
                model.tet_indices,
                model.tet_poses,
                model.tet_materials,
                self.particle_adjacency,
                self.particle_forces,
                self.particle_hessians,
            ]
            if self.use_particle_tile_solve:
                per_block = self._tiled_elasticity_particles_per_block
                blocks = (particles.size + per_block - 1) // per_block
                wp.launch(
                    self._tiled_elasticity_kernel,
                    dim=blocks * per_block * TILE_SIZE_TRI_MESH_ELASTICITY_SOLVE,
                    block_dim=per_block * TILE_SIZE_TRI_MESH_ELASTICITY_SOLVE,
                    inputs=elasticity,
                    outputs=[self.particle_displacements],
                    device=self.device,
                )
            else:
                wp.launch(
                    solve_elasticity,
                    dim=particles.size,
                    inputs=elasticity,
                    outputs=[self.particle_displacements],
                    device=self.device,
                )
            self._penetration_free_truncation(state_in, contacts)
        wp.copy(state_out.particle_q, state_in.particle_q)

    def _penetration_free_truncation(self, state, contacts):
        color, colors = self._color, len(self.model.particle_color_groups)
        if color >= 0:
            self._color += 1
        if not self.particle_enable_self_contact or self.rigid_soft_enable_dat:
            return super()._penetration_free_truncation(state, contacts)
        bound = self._motion_bound
        lists = self.contact_lists
        if color < 0 or self.truncation == "colour":
            if lists is None:  # Newton's own full pass
                return super()._penetration_free_truncation(state, contacts)
            bucket = lists.all_bucket
        elif self.truncation == "iteration":
            if color < colors - 1:  # publish, clamped to the isotropic bound
                self._apply(self._ones, bound, state)
                return None
            bucket = lists.all_bucket
        else:  # own_colour
            bucket = color
        self.truncation_ts.fill_(1.0)
        lists.truncate(
            bucket,
            self.pos_prev_collision_detection,
            self.particle_displacements,
            self.model.tri_indices,
            self.model.edge_indices,
            self.dat_conservative_bound_relaxation,
            self.truncation_ts,
            project_passes=self.projection_passes,
            floor_z=self.floor_z,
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

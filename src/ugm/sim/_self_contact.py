"""Self-contact records sorted by colour, once per detection, for ``TruncatingVBD``.

Newton (1.8) evaluates self-contact forces and truncation planes by walking every row of its
detection buffers (one row per vertex and per edge, most of them empty) in every colour's
launch, skipping the records that have no vertex of that colour: ``iterations x colours``
scans of the whole scene per substep, and the bookkeeping costs 30x the cloth's own solve.

Here each detection is followed by a counting sort of its records into buckets: bucket ``c``
(one per colour) holds every record with a vertex of colour ``c``, the last bucket every record
once. A colour's force and truncation launches then walk only their own bucket, one thread per
record (grid-stride over a fixed worker count, so CUDA graphs capture them). A record is

- vertex-triangle: slot ``s`` of ``collision_info.vertex_colliding_triangles`` (the pair
  ``[2s], [2s + 1]`` = vertex, triangle);
- edge-edge: slot ``s`` of ``collision_info.edge_colliding_edges`` (edges ``[2s], [2s + 1]``).

The truncation needs each pair's separating direction at the detection's positions (Newton's
``find_*_separator``, the costly part of its ``create_*_division_plane_closest_pt``); those
positions stay the truncation's reference until the next detection, so the directions are
found once per detection, per record, and each pass only places the plane between the
supports for the current displacements (Newton's ``place_dat_division_plane``).

A record touches at most 4 colours, so the buckets of one kind never hold more than 5 x that
kind's buffer capacity. The evaluations are Newton's own functions on the same records: the
forces equal Newton's up to the order of floating-point sums, the truncation equals Newton's
bit for bit (the same arithmetic, and a minimum does not depend on order).
"""

from __future__ import annotations

import warp as wp
from newton._src.geometry.kernels import triangle_closest_point
from newton._src.geometry.tri_mesh_collision import (
    TriMeshCollisionInfo,
    get_edge_colliding_edges_count,
    get_vertex_colliding_triangles_count,
)
from newton._src.solvers.vbd.particle_vbd_kernels import (
    NUM_THREADS_PER_COLLISION_PRIMITIVE,
    evaluate_edge_edge_contact_2_vertices,
    evaluate_self_contact_force_norm,
    evaluate_vertex_triangle_collision_force_hessian_4_vertices,
)
from newton._src.solvers.vbd.rigid_vbd_kernels import (
    dat_separation_epsilon,
    find_edge_edge_separator,
    find_vertex_triangle_separator,
    place_dat_division_plane,
    planar_truncation_t,
)

__all__ = ["ColourContactLists"]

_BUCKET_SLACK = 5  # buckets a record can land in: its (at most 4) distinct colours + "all"
_CUDA_LANES = 256  # counters per bucket in the sort on a GPU
_LANE_RUN = 128  # neighbouring threads (four CUDA warps) that count on one lane


@wp.struct
class Buckets:
    """Where each bucket's records are: bucket ``b`` is ``entries[start[b]:start[b + 1]]``, each
    entry a buffer slot; vertex-triangle (``vt_``) and edge-edge (``ee_``) apart."""

    vt_start: wp.array[int]
    vt_entries: wp.array[int]
    ee_start: wp.array[int]
    ee_entries: wp.array[int]


@wp.struct
class Separators:
    """Per buffer slot, the pair's separating direction at the detection's positions: unit
    normal (towards the vertex, or the first edge), the support point on the other side, and
    (gap, band) in sim units (band < 0: no separator, the pair is left unconstrained)."""

    vt_normal: wp.array[wp.vec3]
    vt_support: wp.array[wp.vec3]
    vt_gap_eps: wp.array[wp.vec2]
    ee_normal: wp.array[wp.vec3]
    ee_support: wp.array[wp.vec3]
    ee_gap_eps: wp.array[wp.vec2]


@wp.func
def _put(
    bucket: int, slot: int, fill: int, lane: int, counts: wp.array2d[int], entries: wp.array[int]
):
    """Count ``slot`` into ``bucket`` on ``lane`` (``fill == 0``), or write it at that lane's
    cursor. A bucket counts on many lanes so that the threads do not all wait on one counter
    (one counter per bucket took 16 ms a detection on 64 tops on an H200)."""
    at = wp.atomic_add(counts, bucket, lane, 1)
    if fill != 0:
        entries[at] = slot


@wp.func
def _put_4(
    slot: int,
    c0: int,
    c1: int,
    c2: int,
    c3: int,
    all_bucket: int,
    fill: int,
    lane: int,
    counts: wp.array2d[int],
    entries: wp.array[int],
):
    """``slot`` into the buckets of its distinct colours ``c0..c3`` and into ``all_bucket``."""
    _put(c0, slot, fill, lane, counts, entries)
    if c1 != c0:
        _put(c1, slot, fill, lane, counts, entries)
    if c2 != c0 and c2 != c1:
        _put(c2, slot, fill, lane, counts, entries)
    if c3 != c0 and c3 != c1 and c3 != c2:
        _put(c3, slot, fill, lane, counts, entries)
    _put(all_bucket, slot, fill, lane, counts, entries)


@wp.kernel
def _sort_records(
    collision_info: TriMeshCollisionInfo,
    tri_indices: wp.array2d[wp.int32],
    edge_indices: wp.array2d[wp.int32],
    particle_colors: wp.array[int],
    all_bucket: int,
    fill: int,
    vt_counts: wp.array2d[int],
    ee_counts: wp.array2d[int],
    vt_entries: wp.array[int],
    ee_entries: wp.array[int],
):
    """One pass over the detection buffers (Newton's layout: a thread group per row); counts
    (and cursors) are (buckets, lanes), a thread's lane fixed by its id, so both passes put a
    record on the same lane. ``_LANE_RUN`` neighbouring threads share a lane, so a lane's
    entries are runs of neighbouring buffer slots and the launches that walk a bucket read the
    buffers in runs (with a lane per thread, neighbouring entries lay 64 rows apart: on an
    H100 a truncation pass over 64 tops took 2.8 ms, against Newton's 0.6; runs of 4, 32 and
    128 threads: 1.1, 0.63 and 0.57 ms, the sort 1.8, 4.2 and 4.1 ms a detection)."""
    t_id = wp.tid()
    lane = (t_id // _LANE_RUN) % vt_counts.shape[1]
    row = t_id // NUM_THREADS_PER_COLLISION_PRIMITIVE
    first = t_id % NUM_THREADS_PER_COLLISION_PRIMITIVE

    if row < collision_info.edge_colliding_edges_buffer_sizes.shape[0]:
        offset = collision_info.edge_colliding_edges_offsets[row]
        k = first
        while k < get_edge_colliding_edges_count(collision_info, row):
            slot = offset + k
            e2 = collision_info.edge_colliding_edges[2 * slot + 1]
            if e2 != -1:
                _put_4(
                    slot,
                    particle_colors[edge_indices[row, 2]],
                    particle_colors[edge_indices[row, 3]],
                    particle_colors[edge_indices[e2, 2]],
                    particle_colors[edge_indices[e2, 3]],
                    all_bucket,
                    fill,
                    lane,
                    ee_counts,
                    ee_entries,
                )
            k += NUM_THREADS_PER_COLLISION_PRIMITIVE

    if row < collision_info.vertex_colliding_triangles_buffer_sizes.shape[0]:
        offset = collision_info.vertex_colliding_triangles_offsets[row]
        k = first
        while k < get_vertex_colliding_triangles_count(collision_info, row):
            slot = offset + k
            tri = collision_info.vertex_colliding_triangles[2 * slot + 1]
            if tri != -1:
                _put_4(
                    slot,
                    particle_colors[row],
                    particle_colors[tri_indices[tri, 0]],
                    particle_colors[tri_indices[tri, 1]],
                    particle_colors[tri_indices[tri, 2]],
                    all_bucket,
                    fill,
                    lane,
                    vt_counts,
                    vt_entries,
                )
            k += NUM_THREADS_PER_COLLISION_PRIMITIVE


@wp.kernel
def _lane_cursors(counts: wp.array2d[int], totals: wp.array[int]):
    """Per bucket (one thread each): its total, and each lane's count replaced by the lane's
    exclusive prefix within the bucket."""
    b = wp.tid()
    total = int(0)  # noqa: RUF046, UP018 (a Warp variable the loop adds to)
    for lane in range(counts.shape[1]):
        n = counts[b, lane]
        counts[b, lane] = total
        total += n
    totals[b] = total


@wp.kernel
def _bucket_starts(
    vt_totals: wp.array[int],
    ee_totals: wp.array[int],
    buckets: Buckets,
):
    """Exclusive prefix sums of the bucket totals (``start[b]..start[b + 1]`` is bucket ``b``)."""
    buckets.vt_start[0] = 0
    buckets.ee_start[0] = 0
    for b in range(vt_totals.shape[0]):
        buckets.vt_start[b + 1] = buckets.vt_start[b] + vt_totals[b]
        buckets.ee_start[b + 1] = buckets.ee_start[b] + ee_totals[b]


@wp.kernel
def _offset_cursors(vt_cursors: wp.array2d[int], ee_cursors: wp.array2d[int], buckets: Buckets):
    """Each lane's cursor moved to its bucket's start: the fill pass writes there."""
    b, lane = wp.tid()
    vt_cursors[b, lane] = vt_cursors[b, lane] + buckets.vt_start[b]
    ee_cursors[b, lane] = ee_cursors[b, lane] + buckets.ee_start[b]


@wp.func
def _friction_mu(mu: float, dis: float, radius: float, ke: float, load_cap: float, mass: float):
    """Newton's friction coefficient for one contact, lowered so that the normal force its
    friction uses is at most ``load_cap x mass`` (``load_cap`` < 0: unbounded, Newton's).

    Friction is linear in ``mu x normal force``, so this equals evaluating Newton's friction with
    the normal force capped. The cap matters inside the log barrier (distances below half the
    contact radius), where the normal force grows as 1 / distance without bound: there a pair a
    hundredth of a millimetre apart carried friction a thousand times its weight, which held
    pressed cloth in place (strands that stretch rather than follow, layers pinned to the table).
    """
    if load_cap < 0.0 or not (0.0 < dis < radius):
        return mu
    dEdD, _d2 = evaluate_self_contact_force_norm(dis, radius, ke)
    normal = -dEdD
    cap = load_cap * mass
    if normal > cap:
        return mu * cap / normal
    return mu


@wp.kernel
def accumulate_listed_self_contact(
    dt: float,
    color: int,
    workers: int,
    pos_prev: wp.array[wp.vec3],
    pos: wp.array[wp.vec3],
    particle_colors: wp.array[int],
    tri_indices: wp.array2d[wp.int32],
    edge_indices: wp.array2d[wp.int32],
    collision_info: TriMeshCollisionInfo,
    buckets: Buckets,
    collision_radius: float,
    soft_contact_ke: float,
    soft_contact_kd: float,
    friction_mu: float,
    friction_epsilon: float,
    edge_edge_parallel_epsilon: float,
    particle_mass: wp.array[float],
    friction_load_cap: float,
    particle_forces: wp.array[wp.vec3],
    particle_hessians: wp.array[wp.mat33],
):
    """Newton's ``accumulate_self_contact_force_and_hessian`` over bucket ``color`` only: the
    contact forces and Hessians on the vertices of colour ``color``; with ``friction_load_cap``
    >= 0 (sim force units per unit of mass) each contact's friction uses a normal force of at
    most that times its vertex's mass (``_friction_mu``; an edge-edge pair: the mean of the
    first edge's two vertices)."""
    i = buckets.vt_start[color] + wp.tid()
    while i < buckets.vt_start[color + 1]:
        slot = buckets.vt_entries[i]
        v = collision_info.vertex_colliding_triangles[2 * slot]
        tri = collision_info.vertex_colliding_triangles[2 * slot + 1]
        a, b, c = tri_indices[tri, 0], tri_indices[tri, 1], tri_indices[tri, 2]
        mu = friction_mu
        if friction_load_cap >= 0.0:
            closest, _bary, _feature = triangle_closest_point(pos[a], pos[b], pos[c], pos[v])
            dis = wp.length(pos[v] - closest)
            mu = _friction_mu(
                friction_mu,
                dis,
                collision_radius,
                soft_contact_ke,
                friction_load_cap,
                particle_mass[v],
            )
        has, f_a, f_b, f_c, f_v, h_a, h_b, h_c, h_v = (
            evaluate_vertex_triangle_collision_force_hessian_4_vertices(
                v,
                tri,
                pos,
                pos_prev,
                tri_indices,
                collision_radius,
                soft_contact_ke,
                soft_contact_kd,
                mu,
                friction_epsilon,
                dt,
            )
        )
        if has:
            if particle_colors[v] == color:
                wp.atomic_add(particle_forces, v, f_v)
                wp.atomic_add(particle_hessians, v, h_v)
            if particle_colors[a] == color:
                wp.atomic_add(particle_forces, a, f_a)
                wp.atomic_add(particle_hessians, a, h_a)
            if particle_colors[b] == color:
                wp.atomic_add(particle_forces, b, f_b)
                wp.atomic_add(particle_hessians, b, h_b)
            if particle_colors[c] == color:
                wp.atomic_add(particle_forces, c, f_c)
                wp.atomic_add(particle_hessians, c, h_c)
        i += workers

    # edge-edge: only the first edge's side (the second edge's own record gives it its force)
    i = buckets.ee_start[color] + wp.tid()
    while i < buckets.ee_start[color + 1]:
        slot = buckets.ee_entries[i]
        e1 = collision_info.edge_colliding_edges[2 * slot]
        e2 = collision_info.edge_colliding_edges[2 * slot + 1]
        v1, v2 = edge_indices[e1, 2], edge_indices[e1, 3]
        own_1 = particle_colors[v1] == color
        own_2 = particle_colors[v2] == color
        if own_1 or own_2:
            mu = friction_mu
            if friction_load_cap >= 0.0:
                v3, v4 = edge_indices[e2, 2], edge_indices[e2, 3]
                st = wp.closest_point_edge_edge(
                    pos[v1], pos[v2], pos[v3], pos[v4], edge_edge_parallel_epsilon
                )
                mu = _friction_mu(
                    friction_mu,
                    st[2],
                    collision_radius,
                    soft_contact_ke,
                    friction_load_cap,
                    0.5 * (particle_mass[v1] + particle_mass[v2]),
                )
            has, f_1, f_2, h_1, h_2 = evaluate_edge_edge_contact_2_vertices(
                e1,
                e2,
                pos,
                pos_prev,
                edge_indices,
                collision_radius,
                soft_contact_ke,
                soft_contact_kd,
                mu,
                friction_epsilon,
                dt,
                edge_edge_parallel_epsilon,
            )
            if has:
                if own_1:
                    wp.atomic_add(particle_forces, v1, f_1)
                    wp.atomic_add(particle_hessians, v1, h_1)
                if own_2:
                    wp.atomic_add(particle_forces, v2, f_2)
                    wp.atomic_add(particle_hessians, v2, h_2)
        i += workers


@wp.struct
class Cuts:
    """Where a truncation pass puts its cuts: ``project == 0``, each particle's step scale
    (``truncation_ts``, (P,) float, lowered); else each particle's summed push along the
    planes' normals and the planes counted (``push`` (P,) vec3, sim units; ``push_count``
    (P,) float)."""

    project: int
    truncation_ts: wp.array[float]
    push: wp.array[wp.vec3]
    push_count: wp.array[float]


@wp.func
def _coordinate_eps(p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, p3: wp.vec3):
    """Newton's separation band for a pair at these positions."""
    scale = 1.0
    scale = wp.max(scale, wp.max(wp.abs(p0)))
    scale = wp.max(scale, wp.max(wp.abs(p1)))
    scale = wp.max(scale, wp.max(wp.abs(p2)))
    scale = wp.max(scale, wp.max(wp.abs(p3)))
    return dat_separation_epsilon(scale)


@wp.kernel
def _find_separators(
    bucket: int,
    workers: int,
    pos: wp.array[wp.vec3],
    tri_indices: wp.array2d[wp.int32],
    edge_indices: wp.array2d[wp.int32],
    collision_info: TriMeshCollisionInfo,
    buckets: Buckets,
    separators: Separators,
):
    """Every record's separating direction at ``pos`` (the detection's positions), by buffer
    slot: normal, the support point on its negative side, gap and band (band < 0: none, the
    pair is left unconstrained as in Newton)."""
    i = buckets.vt_start[bucket] + wp.tid()
    while i < buckets.vt_start[bucket + 1]:
        slot = buckets.vt_entries[i]
        v = collision_info.vertex_colliding_triangles[2 * slot]
        tri = collision_info.vertex_colliding_triangles[2 * slot + 1]
        pv = pos[v]
        p1, p2, p3 = pos[tri_indices[tri, 0]], pos[tri_indices[tri, 1]], pos[tri_indices[tri, 2]]
        eps = _coordinate_eps(pv, p1, p2, p3)
        valid, n, _vertex_support, support, gap, _candidate = find_vertex_triangle_separator(
            pv, p1, p2, p3, wp.vec3(0.0), eps
        )
        separators.vt_normal[slot] = n
        separators.vt_support[slot] = support
        separators.vt_gap_eps[slot] = wp.vec2(gap, wp.where(valid, eps, -1.0))
        i += workers

    i = buckets.ee_start[bucket] + wp.tid()
    while i < buckets.ee_start[bucket + 1]:
        slot = buckets.ee_entries[i]
        e1 = collision_info.edge_colliding_edges[2 * slot]
        e2 = collision_info.edge_colliding_edges[2 * slot + 1]
        pa0, pa1 = pos[edge_indices[e1, 2]], pos[edge_indices[e1, 3]]
        pb0, pb1 = pos[edge_indices[e2, 2]], pos[edge_indices[e2, 3]]
        eps = _coordinate_eps(pa0, pa1, pb0, pb1)
        valid, n, _edge_support, support, gap, _candidate = find_edge_edge_separator(
            pa0, pa1, pb0, pb1, wp.vec3(0.0), eps
        )
        separators.ee_normal[slot] = n
        separators.ee_support[slot] = support
        separators.ee_gap_eps[slot] = wp.vec2(gap, wp.where(valid, eps, -1.0))
        i += workers


@wp.func
def _cut(
    i: int, p: wp.vec3, delta: wp.vec3, n: wp.vec3, d: wp.vec3, gamma: float, eps: float, cuts: Cuts
):
    """Particle ``i`` (at ``p``, moving by ``delta``) kept on the ``n`` side of the plane:
    with ``cuts.project == 0`` its step scale lowered (Newton's ``planar_truncation_t``);
    else the normal part of its step that crosses the plane added to its push along ``n``
    (its end then keeps the ``1 - gamma`` share of its clearance that the scaled step keeps)
    and the plane counted."""
    if cuts.project == 0:
        t = planar_truncation_t(p, delta, n, d, gamma, eps)
        if t < 1.0:
            wp.atomic_min(cuts.truncation_ts, i, t)
    else:
        s0 = wp.dot(n, p - d) - eps
        s1 = s0 + wp.dot(n, delta)
        push = float(0.0)  # noqa: UP018 (a Warp variable the branches assign)
        if s0 >= 0.0:
            if s1 < 0.0:
                push = (1.0 - gamma) * s0 - s1
        elif s1 < s0:  # a wrong-side start may not go deeper (as Newton's)
            push = s0 - s1
        if push > 0.0:
            wp.atomic_add(cuts.push, i, push * n)
            wp.atomic_add(cuts.push_count, i, 1.0)


@wp.kernel
def truncate_at_floor(
    floor_z: float,
    gamma: float,
    pos: wp.array[wp.vec3],
    displacement_in: wp.array[wp.vec3],
    cuts: Cuts,
):
    """The table as one more division plane: every particle's centre kept above ``floor_z``
    (a particle already below may rise, not sink further), as ``_cut`` keeps it on its side
    of a contact's plane."""
    i = wp.tid()
    floor = wp.vec3(0.0, 0.0, floor_z)
    _cut(i, pos[i], displacement_in[i], wp.vec3(0.0, 0.0, 1.0), floor, gamma, 0.0, cuts)


@wp.kernel
def apply_mean_push(
    push: wp.array[wp.vec3],
    push_count: wp.array[float],
    displacement: wp.array[wp.vec3],
):
    """Every pushed particle's step moved by the mean of its pushes (the pushes zeroed)."""
    i = wp.tid()
    count = push_count[i]
    if count > 0.0:
        displacement[i] = displacement[i] + push[i] / count
        push[i] = wp.vec3(0.0)
        push_count[i] = 0.0


@wp.kernel
def truncate_listed(
    bucket: int,
    workers: int,
    pos: wp.array[wp.vec3],
    displacement_in: wp.array[wp.vec3],
    tri_indices: wp.array2d[wp.int32],
    edge_indices: wp.array2d[wp.int32],
    collision_info: TriMeshCollisionInfo,
    buckets: Buckets,
    separators: Separators,
    gamma: float,
    cuts: Cuts,
):
    """Newton's ``apply_planar_truncation_parallel_by_collision`` over one bucket's records:
    each pair's division plane (its direction from ``_find_separators``), every one of its
    four vertices cut to its side (or pushed back across it, see ``_cut``).
    ``pos``: the detection's positions."""
    i = buckets.ee_start[bucket] + wp.tid()
    while i < buckets.ee_start[bucket + 1]:
        slot = buckets.ee_entries[i]
        eps = separators.ee_gap_eps[slot][1]
        if eps > 0.0:
            e1 = collision_info.edge_colliding_edges[2 * slot]
            e2 = collision_info.edge_colliding_edges[2 * slot + 1]
            a0, a1 = edge_indices[e1, 2], edge_indices[e1, 3]
            b0, b1 = edge_indices[e2, 2], edge_indices[e2, 3]
            da0, da1 = displacement_in[a0], displacement_in[a1]
            db0, db1 = displacement_in[b0], displacement_in[b1]
            n = separators.ee_normal[slot]  # towards the first edge
            approach_a = wp.max(wp.vec3(-wp.dot(n, da0), -wp.dot(n, da1), 0.0))
            approach_b = wp.max(wp.vec3(wp.dot(n, db0), wp.dot(n, db1), 0.0))
            d, _lmbd = place_dat_division_plane(
                n,
                separators.ee_support[slot],
                separators.ee_gap_eps[slot][0],
                approach_a,
                approach_b,
                eps,
            )
            _cut(a0, pos[a0], da0, n, d, gamma, eps, cuts)
            _cut(a1, pos[a1], da1, n, d, gamma, eps, cuts)
            _cut(b0, pos[b0], db0, -n, d, gamma, eps, cuts)
            _cut(b1, pos[b1], db1, -n, d, gamma, eps, cuts)
        i += workers

    i = buckets.vt_start[bucket] + wp.tid()
    while i < buckets.vt_start[bucket + 1]:
        slot = buckets.vt_entries[i]
        eps = separators.vt_gap_eps[slot][1]
        if eps > 0.0:
            v = collision_info.vertex_colliding_triangles[2 * slot]
            tri = collision_info.vertex_colliding_triangles[2 * slot + 1]
            ta, tb, tc = tri_indices[tri, 0], tri_indices[tri, 1], tri_indices[tri, 2]
            dv = displacement_in[v]
            d1, d2, d3 = displacement_in[ta], displacement_in[tb], displacement_in[tc]
            n = separators.vt_normal[slot]  # towards the vertex
            approach_v = wp.max(-wp.dot(n, dv), 0.0)
            approach_t = wp.max(wp.vec4(wp.dot(n, d1), wp.dot(n, d2), wp.dot(n, d3), 0.0))
            d, _lmbd = place_dat_division_plane(
                n,
                separators.vt_support[slot],
                separators.vt_gap_eps[slot][0],
                approach_v,
                approach_t,
                eps,
            )
            _cut(v, pos[v], dv, n, d, gamma, eps, cuts)
            _cut(ta, pos[ta], d1, -n, d, gamma, eps, cuts)
            _cut(tb, pos[tb], d2, -n, d, gamma, eps, cuts)
            _cut(tc, pos[tc], d3, -n, d, gamma, eps, cuts)
        i += workers


class ColourContactLists:
    """The buckets of one solver's detection buffers and their records' separating directions
    (see the module docstring).

    Args:
        collision_info: the solver's ``trimesh_collision_info`` (filled by every detection).
        particle_colors: ``(P,) int`` colour of every particle.
        colour_count: number of colours (buckets ``0..colour_count - 1``; ``colour_count`` is
            the bucket of all records).
        device: Warp device.

    Attributes:
        buckets: the ``Buckets`` (starts ``(colour_count + 2,)``, entries ``(5 x buffer
            capacity,)`` of each kind).
        separators: the ``Separators`` of every buffer slot.
        workers: threads of every launch over a bucket (each strides over its records).
    """

    def __init__(
        self,
        collision_info,
        particle_colors: wp.array,
        colour_count: int,
        *,
        device,
        lanes: int | None = None,
    ):
        self.collision_info = collision_info
        self.particle_colors = particle_colors
        self.all_bucket = colour_count
        self.device = wp.get_device(device)
        self.workers = self.device.sm_count * 1024 if self.device.is_cuda else 1
        if lanes is None:  # counters per bucket in the sort (one thread on the CPU: no waits)
            lanes = _CUDA_LANES if self.device.is_cuda else 1
        buckets = colour_count + 1
        self._vt_counts = wp.zeros((buckets, lanes), dtype=int, device=device)
        self._ee_counts = wp.zeros((buckets, lanes), dtype=int, device=device)
        self._vt_totals = wp.zeros(buckets, dtype=int, device=device)
        self._ee_totals = wp.zeros(buckets, dtype=int, device=device)
        vt_slots = collision_info.vertex_colliding_triangles.shape[0] // 2
        ee_slots = collision_info.edge_colliding_edges.shape[0] // 2
        # The entries and separators are left unset (wp.empty): zero-filling them took 4.2 s
        # of a 64-top build on the CPU (1.5 GB for the edge entries), and no launch reads
        # them before a build writes them: entries are read between bucket starts (zero
        # until a build), separators for the records of bucket "all" (holding every record).
        self.buckets = Buckets()
        self.buckets.vt_start = wp.zeros(colour_count + 2, dtype=int, device=device)
        self.buckets.ee_start = wp.zeros(colour_count + 2, dtype=int, device=device)
        self.buckets.vt_entries = wp.empty(_BUCKET_SLACK * vt_slots, dtype=int, device=device)
        self.buckets.ee_entries = wp.empty(_BUCKET_SLACK * ee_slots, dtype=int, device=device)
        self.separators = Separators()
        self.separators.vt_normal = wp.empty(vt_slots, dtype=wp.vec3, device=device)
        self.separators.vt_support = wp.empty(vt_slots, dtype=wp.vec3, device=device)
        self.separators.vt_gap_eps = wp.empty(vt_slots, dtype=wp.vec2, device=device)
        self.separators.ee_normal = wp.empty(ee_slots, dtype=wp.vec3, device=device)
        self.separators.ee_support = wp.empty(ee_slots, dtype=wp.vec3, device=device)
        self.separators.ee_gap_eps = wp.empty(ee_slots, dtype=wp.vec2, device=device)
        particles = particle_colors.shape[0]
        self._push = wp.zeros(particles, dtype=wp.vec3, device=device)  # (P,) sim units
        self._push_count = wp.zeros(particles, dtype=float, device=device)  # (P,)

    def build(self, pos: wp.array, tri_indices: wp.array, edge_indices: wp.array) -> None:
        """Sort the records now in ``collision_info`` into the buckets and find their
        separating directions at ``pos`` ((P,) vec3, the positions the detection used)."""
        info = self.collision_info
        dim = NUM_THREADS_PER_COLLISION_PRIMITIVE * max(
            info.vertex_colliding_triangles_buffer_sizes.shape[0],
            info.edge_colliding_edges_buffer_sizes.shape[0],
        )
        self._vt_counts.zero_()
        self._ee_counts.zero_()
        for fill in (0, 1):  # count, then (after the starts) write
            wp.launch(
                _sort_records,
                dim=dim,
                inputs=[
                    info,
                    tri_indices,
                    edge_indices,
                    self.particle_colors,
                    self.all_bucket,
                    fill,
                    self._vt_counts,
                    self._ee_counts,
                    self.buckets.vt_entries,
                    self.buckets.ee_entries,
                ],
                device=self.device,
            )
            if fill == 0:  # the counts become the lanes' write cursors
                buckets, lanes = self._vt_counts.shape
                for counts, totals in (
                    (self._vt_counts, self._vt_totals),
                    (self._ee_counts, self._ee_totals),
                ):
                    wp.launch(
                        _lane_cursors, dim=buckets, inputs=[counts, totals], device=self.device
                    )
                wp.launch(
                    _bucket_starts,
                    dim=1,
                    inputs=[self._vt_totals, self._ee_totals, self.buckets],
                    device=self.device,
                )
                wp.launch(
                    _offset_cursors,
                    dim=(buckets, lanes),
                    inputs=[self._vt_counts, self._ee_counts, self.buckets],
                    device=self.device,
                )
        wp.launch(
            _find_separators,
            dim=self.workers,
            inputs=[
                self.all_bucket,
                self.workers,
                pos,
                tri_indices,
                edge_indices,
                info,
                self.buckets,
                self.separators,
            ],
            device=self.device,
        )

    def truncate(
        self,
        bucket: int,
        pos: wp.array,
        displacement: wp.array,
        tri_indices: wp.array,
        edge_indices: wp.array,
        gamma: float,
        truncation_ts: wp.array,
        *,
        project_passes: int = 0,
        floor_z: float | None = None,
    ) -> None:
        """Lower ``truncation_ts`` ((P,) float) so that every record of ``bucket`` keeps its
        vertices (at ``pos`` + ``displacement``) on their sides of its division plane, and,
        with ``floor_z`` (sim units), every particle's centre above that height (the table:
        its contact is a penalty force, which touching layers held apart by the planes could
        ratchet through, docs/benchmarks.md).

        With ``project_passes`` > 0, first that many times: every vertex whose step crosses
        a plane is pushed back along the planes' normals by the mean of the crossings,
        ``displacement`` ((P,) vec3) updated in place. A step that slides along a plane then
        keeps its sliding part, where the scale alone would shorten the whole step; the scale
        that follows keeps Newton's guarantee whatever the pushes did."""
        for project in [1] * project_passes + [0]:
            cuts = Cuts()
            cuts.project = project
            cuts.truncation_ts = truncation_ts
            cuts.push, cuts.push_count = self._push, self._push_count
            wp.launch(
                truncate_listed,
                dim=self.workers,
                inputs=[
                    bucket,
                    self.workers,
                    pos,
                    displacement,
                    tri_indices,
                    edge_indices,
                    self.collision_info,
                    self.buckets,
                    self.separators,
                    gamma,
                    cuts,
                ],
                device=self.device,
            )
            if floor_z is not None:
                wp.launch(
                    truncate_at_floor,
                    dim=displacement.shape[0],
                    inputs=[floor_z, gamma, pos, displacement, cuts],
                    device=self.device,
                )
            if project:
                wp.launch(
                    apply_mean_push,
                    dim=displacement.shape[0],
                    inputs=[self._push, self._push_count],
                    outputs=[displacement],
                    device=self.device,
                )

"""Warp kernels of the simulator: kinematic grippers and air drag."""

from __future__ import annotations

import warp as wp


@wp.kernel
def drive_grasped(
    grasp_slot: wp.array[wp.int32],  # (P,) gripper slot of each particle, -1 if free
    grasp_offset: wp.array[wp.vec3],  # (P,) particle minus gripper point at grasp time
    path: wp.array2d[wp.vec3],  # (frames + 1, slots) gripper point at each frame boundary
    frame: wp.array[wp.int32],  # (W,) each world's current frame of its path
    arms: int,  # gripper slots per world: slot s belongs to world s // arms
    alpha: float,  # fraction of the frame done at the end of this substep
    frame_dt: float,
    q: wp.array[wp.vec3],
    qd: wp.array[wp.vec3],
):
    """Moves grasped particles with their gripper: position at the end of the substep, and the
    gripper's velocity over this frame."""
    p = wp.tid()
    slot = grasp_slot[p]
    if slot < 0:
        return
    f = frame[slot // arms]
    a = path[f, slot]
    b = path[f + 1, slot]
    q[p] = a + alpha * (b - a) + grasp_offset[p]
    qd[p] = (b - a) / frame_dt


@wp.kernel
def advance_frame(frame: wp.array[wp.int32], last: wp.array[wp.int32]):
    """Moves each world's gripper path (one thread per world) on by one frame, stopping at
    its last one."""
    w = wp.tid()
    if frame[w] < last[w]:
        frame[w] = frame[w] + 1


@wp.kernel
def add_air_drag(
    tri_indices: wp.array2d[wp.int32],  # (T, 3) triangle vertices
    q: wp.array[wp.vec3],
    qd: wp.array[wp.vec3],
    density: float,  # cloth mass per area, solver units
    drag: float,  # normal acceleration per squared normal speed, 1 / solver length
    forces: wp.array[wp.vec3],  # (P,) external particle forces, accumulated into
):
    """Quadratic air drag on each triangle, against its normal and relative to still air:
    acceleration ``-drag (v . n) |v . n| n`` for the triangle's mean velocity ``v``, as a force
    on its mass (density x area), a third on each of its vertices."""
    t = wp.tid()
    i = tri_indices[t, 0]
    j = tri_indices[t, 1]
    k = tri_indices[t, 2]
    normal = wp.cross(q[j] - q[i], q[k] - q[i])
    twice_area = wp.length(normal)
    if twice_area == 0.0:
        return
    n = normal / twice_area
    v = (qd[i] + qd[j] + qd[k]) / 3.0
    vn = wp.dot(v, n)
    f = n * (-drag * vn * wp.abs(vn) * density * 0.5 * twice_area / 3.0)
    wp.atomic_add(forces, i, f)
    wp.atomic_add(forces, j, f)
    wp.atomic_add(forces, k, f)

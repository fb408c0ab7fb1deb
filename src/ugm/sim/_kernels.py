"""Warp kernels of the simulator: kinematic grippers and per-world health checks."""

from __future__ import annotations

import warp as wp


@wp.kernel
def drive_grasped(
    grasp_slot: wp.array[wp.int32],  # (P,) gripper slot of each particle, -1 if free
    grasp_offset: wp.array[wp.vec3],  # (P,) particle minus gripper point at grasp time
    path: wp.array2d[wp.vec3],  # (frames + 1, slots) gripper point at each frame boundary
    frame: wp.array[wp.int32],  # (1,) current frame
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
    f = frame[0]
    a = path[f, slot]
    b = path[f + 1, slot]
    q[p] = a + alpha * (b - a) + grasp_offset[p]
    qd[p] = (b - a) / frame_dt


@wp.kernel
def advance_frame(frame: wp.array[wp.int32], last: wp.array[wp.int32]):
    """Moves the gripper paths on by one frame, stopping at the last one."""
    if frame[0] < last[0]:
        frame[0] = frame[0] + 1

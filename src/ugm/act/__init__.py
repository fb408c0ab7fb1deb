"""``ugm-act``: a depth camera's point cloud in, a task's actions out.

    from ugm.act import Actor

    actor = Actor.load("model.ckpt", "fold.thirds-demo.npz")   # a ugm-train checkpoint, a ugm-demo
    actions = actor.act("scan.ply", units="auto")              # or an (N, 3) array; camera=...
    for stage in actions.stages:
        stage.points, stage.scores, stage.primitive            # input frame; table frame, m
    actor.save(actions, "out/")                                # actions.json, actions.png

The cloud may be in any camera frame, in metres or millimetres: it is mapped into the table
frame (from the camera's extrinsics, or the table plane found in it), the garment is segmented
and sampled as the simulator's camera samples it, and each stage's points are chosen by the
code ``ugm-evaluate``'s ``ours`` policy runs. Bad clouds raise :class:`CloudError`.
"""

from ugm.act._src.actor import Actions, Actor, StageActions
from ugm.act._src.cloud import FORMATS, CloudError, read_cloud
from ugm.act._src.segment import GarmentOptions, segment_garment
from ugm.act._src.table import (
    PlaneOptions,
    TableFrame,
    extrinsics_frame,
    find_table,
    read_extrinsics,
)

__all__ = [
    "FORMATS",
    "Actions",
    "Actor",
    "CloudError",
    "GarmentOptions",
    "PlaneOptions",
    "StageActions",
    "TableFrame",
    "extrinsics_frame",
    "find_table",
    "read_cloud",
    "read_extrinsics",
    "segment_garment",
]

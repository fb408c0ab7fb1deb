"""The one simulator every part of ugm shares: garments as Newton VBD cloth with self-contact,
kinematic grippers, manipulation primitives, a ray-cast camera and task metrics.

This is the only package of ugm that imports warp or newton.
"""

from ugm.sim import metrics
from ugm.sim.camera import CameraConfig, Observation, TopDownCamera
from ugm.sim.config import ClothConfig, GripperConfig, RackConfig, SimConfig
from ugm.sim.sim import ActionResult, GarmentSim, Move

__all__ = [
    "ActionResult",
    "CameraConfig",
    "ClothConfig",
    "GarmentSim",
    "GripperConfig",
    "Move",
    "Observation",
    "RackConfig",
    "SimConfig",
    "TopDownCamera",
    "metrics",
]

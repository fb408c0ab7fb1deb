"""Simulator settings (``conf/sim/``): cloth material, contact, grippers, rack, camera.

Lengths, speeds and times are metres and seconds. The Newton VBD material and contact
coefficients are the solver's own numbers at its working scale of centimetres (``scale`` internal
units per metre), the scale Newton's cloth examples are tuned at; they are passed through as is.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ugm.sim.camera import CameraConfig

__all__ = ["ClothConfig", "GripperConfig", "RackConfig", "SimConfig"]


@dataclass(frozen=True, kw_only=True)
class ClothConfig:
    """Cloth material and contact (Newton VBD coefficients at centimetre scale).

    Attributes:
        density: mass per area of one layer, Newton VBD units (kg/cm^2 as the examples use).
        stretch_ke, shear_ka, stretch_kd: membrane stiffness, area stiffness and damping.
        bend_ke, bend_kd: bending stiffness and damping.
        particle_radius: particle radius for table and rack contact, m.
        self_contact: VBD vertex-triangle and edge-edge self-contact on.
        self_contact_margin: self-contact interaction distance, m (below the layer gap).
        self_contact_gap: extra self-contact detection distance, m. Newton's VBD never moves a
            particle more than 0.425 x (margin + gap) between two self-contact detections (its
            penetration-free truncation), so this also caps the cloth's speed: with detection
            ``"twice"`` per substep 2 x 0.425 x 1.5 cm = 12.75 mm per substep, 3.8 m/s at 300
            substeps/s (measured, docs/benchmarks.md), enough for a fall from 0.75 m; a 3 mm
            gap caps it at 1.5 m/s.
        self_contact_detection: when in a substep self-contact detection runs: ``"twice"``
            (before and after the solver's initialisation, Newton's default), ``"once"``
            (before it; seen to leave a tangled garment pinned in mid-air after a fling) or
            ``"iterations"`` (before it, then before every
            ``self_contact_detection_interval``-th VBD iteration) or ``"moved"`` (before it,
            then before every ``self_contact_detection_interval``-th iteration only where some
            particle has used more than ``self_contact_redetect`` of its motion budget since
            the last detection: cloth at rest or moving slowly is detected once a substep,
            fast cloth as often as it needs; on a GPU this mode steps without a CUDA graph).
            Each detection resets the motion budget of the truncation (0.42 x (margin + gap)
            per particle), so more detections let the cloth move farther per substep, at
            their cost.
        self_contact_detection_interval: for ``"iterations"``: detect before iterations k,
            2k, ... (k this value, >= 1); for ``"moved"``: where it may detect.
        self_contact_redetect: for ``"moved"``: the share of the motion budget (0 < x < 1)
            some particle must have used since the last detection for the next one to run
            (at 1 none would: the truncation stops every step at its budget, so ``"once"``).
            Undetected pairs stay apart either way (each particle's step from its last
            detection stays within the budget); a small share keeps a fast particle from
            running into its budget in the iterations before the next check.
        self_contact_truncation: when the penetration-free truncation runs within an
            iteration (``ugm.sim._vbd``): ``"colour"`` (after every colour over every contact,
            Newton's own), ``"own_colour"`` (after every colour over the contacts that colour
            moved: the same guarantee, fewer planes) or ``"iteration"`` (once per iteration
            over every contact, the colours between clamped to the isotropic bound only).
        self_contact_projection_passes: before each truncation, push every particle whose
            step crosses a contact plane back along the planes' normals this many times (the
            mean of its crossings each time), so that a step sliding along a plane keeps its
            sliding part; the truncation's scale then keeps Newton's guarantee. 0: Newton's
            scale alone, which shortens the whole step of a particle near any plane.
        self_contact_table_plane: truncate every particle's step against the table's plane
            too (its centre never goes below the table top), as against a contact's plane.
            The table's contact is otherwise a penalty force alone, and crumpled layers held
            apart by the self-contact planes sank through it by up to 2 cm.
        self_contact_lists: sort the detected pairs by colour after each detection, so that a
            colour's self-contact launches walk only its own pairs (``ugm.sim._self_contact``;
            the same forces up to float rounding); false runs Newton's kernels, which walk
            every pair of the scene for every colour (kept for comparison); its truncation
            kernel only with ``self_contact_table_plane`` off, as the table's plane is ours.
        self_contact_vertex_buffer, self_contact_edge_buffer: contacts kept per vertex
            (vertex-triangle) and per edge (edge-edge); pairs beyond them are dropped
            silently by Newton's detection, so too small lets layers pass through.
        self_contact_rebuild_bvh: rebuild the self-contact BVHs from the current positions
            once per frame (Newton otherwise builds them on the flat state and only refits
            them, so on a crumpled garment every query visits more of the tree).
        color_bending: graph colouring that counts bending neighbours (Newton's default,
            more colours) or only triangle neighbours (fewer colours, so fewer kernel
            launches per iteration; bending pairs of one colour then update in one pass).
        contact_ke, contact_kd, friction: cloth-table, cloth-rack and self-contact response.
        self_friction: friction between touching cloth (self-contact) where it should differ
            from ``friction``, which then stays the cloth-table and cloth-rack coefficient;
            None: ``friction`` everywhere. Newton mixes the cloth's coefficient with the
            shape's by their geometric mean for cloth-shape contact, so the shapes get
            ``friction^2 / self_friction`` (hence ``self_friction > 0``).
        self_friction_load: the largest normal force a cloth-cloth contact's friction may use,
            in multiples of its vertex's weight (None, the default: unbounded, Newton's). Newton's
            self-contact force is a log barrier below half the contact margin, growing as
            1 / distance, and friction is mu times it: pairs pressed a hundredth of a
            millimetre apart held a thousand times their weight by friction, so the cloth
            next to a grasp stretched into strands rather than follow, and pressed layers
            stayed pinned to the table (docs/benchmarks.md, "Friction of the barrier").
            The normal force itself is untouched. Needs ``self_contact_lists`` (null with
            Newton's kernels).
        friction_epsilon: relative sliding speed below which friction (cloth-cloth, table,
            rack) is smoothed from Coulomb's constant force to a viscous one, m/s (Newton's
            IPC-style ``friction_epsilon``, whose default 1e-2 is m/s at metre scale). Far
            below 1 cm/s the stuck-friction stiffness (mu x normal force / (epsilon x dt))
            outgrows what the VBD iterations resolve, and touching layers jitter at
            0.05-0.1 m/s without ever coming to rest (docs/benchmarks.md, "Cloth that
            comes to rest").
        air_drag: quadratic air drag on each triangle against its normal, 1/m: the cloth
            decelerates by ``air_drag x v_n^2`` (``v_n`` its speed along its normal, m/s),
            i.e. ``rho_air x C_d / (2 x mass per area)``; about 2-5 for cotton (1.2 kg/m^3,
            C_d ~1, 0.15-0.3 kg/m^2). 0 turns it off (Newton's VBD has no air of its own).
    """

    density: float = 0.002
    stretch_ke: float = 1.0e4
    shear_ka: float = 1.0e4
    stretch_kd: float = 1.5e-2
    bend_ke: float = 5.0
    bend_kd: float = 0.5
    particle_radius: float = 0.004
    self_contact: bool = True
    self_contact_margin: float = 0.003
    self_contact_gap: float = 0.012
    self_contact_detection: str = "twice"
    self_contact_detection_interval: int = 1
    self_contact_redetect: float = 0.5
    self_contact_truncation: str = "colour"
    self_contact_projection_passes: int = 0
    self_contact_table_plane: bool = True
    self_contact_lists: bool = True
    self_contact_vertex_buffer: int = 32
    self_contact_edge_buffer: int = 64
    self_contact_rebuild_bvh: bool = False
    color_bending: bool = True
    contact_ke: float = 1.0e5
    contact_kd: float = 10.0
    friction: float = 0.5
    self_friction: float | None = None
    self_friction_load: float | None = None
    friction_epsilon: float = 0.01
    air_drag: float = 0.0


SELF_CONTACT_DETECTIONS = ("once", "twice", "iterations", "moved")
GRASP_RULES = ("topmost", "sheet")
FLING_REACHES = ("flat", "hanging")


@dataclass(frozen=True)
class GripperConfig:
    """Kinematic grippers.

    Attributes:
        grasp: which particles a gripper at a pick point attaches (where none qualifies, the
            triangle the point lies on):

            - ``"topmost"``: those within ``grasp_radius`` horizontally and within
              ``grasp_depth`` of the highest of them, as a gripper as wide as the radius
              would meet first. On a crumpled heap that can be the top of a fold beside the
              point, far from it on the garment.
            - ``"sheet"``: the point's own sheet (within ``grasp_radius`` of it both in space
              and on the garment laid flat) and the layers pinched with it (within the
              radius horizontally and ``grasp_depth`` of the point's height), as a pinch
              at the point takes.
        grasp_radius: the gripper's reach, m; on a mesh coarser than this it reaches 1.1 edge
            lengths, so that a single particle never carries the garment.
        grasp_depth: see ``grasp``, m.
        pick_tolerance: a pick point farther than this from the cloth's surface (its nearest
            triangle) is invalid, m.
        speed: gripper travel speed, m/s.
        lift_height: how high pick-and-place lifts above the higher of pick and place, m.
        fling_speed: a fling's top swing speed, m/s. The cloth whips faster than the grippers,
            so this must stay well below the solver's speed cap (see
            ``ClothConfig.self_contact_gap``): with 300 substeps/s a 1.6 m/s swing leaves a
            flung top folded over itself, 1.0 m/s lays it flat.
        fling_froude: the swing speed for a garment hanging ``L`` below the grippers is
            ``fling_froude x sqrt(g L)`` (a pendulum's speed scale), at most ``fling_speed``.
        fling_clearance: a fling lifts the garment's lowest point this far above the table, m.
        fling_lift_tries: how many times a fling lifts on (by the shortfall) while the
            garment's lowest point is below ``fling_clearance`` once stretched.
        fling_max_height: the grippers' highest point in a fling, m.
        fling_stretch: a fling stretches the grasped points this fraction of their flat
            distance apart.
        fling_max_width: the grippers' widest spread, m.
        fling_forward: forward swing, a fraction of the hanging length.
        fling_back: backward pull while lowering, behind the grasp point, a fraction of the
            hanging length (0.5 centres the laid garment on where it was grasped).
        fling_reach: the hanging length that sizes the swing's forward and backward travel:
            ``"flat"``, the farthest flat point from the grasp line (what the lift starts
            from); ``"hanging"``, as measured once lifted: the grippers' height less the
            garment's lowest point, so that a garment lifted on (a crumpled one hangs
            longer than it lies) is laid down along a slope as long as it hangs.
        fling_centre: once the garment hangs free (lifted, stretched), the grippers carry it
            to the table's centre before the swing, so that it is laid down centred there
            (FlingBot's fixed fling position), the carry timed to a whole number of the
            garment's swing periods so that it arrives still; otherwise it is flung where it
            was grasped, and each fling lays it about half its length towards the grasped
            edge, until it leaves the camera's view.
    """

    grasp: str = "topmost"
    grasp_radius: float = 0.025
    grasp_depth: float = 0.012
    pick_tolerance: float = 0.04
    speed: float = 0.6
    lift_height: float = 0.12
    fling_speed: float = 1.6
    fling_froude: float = 0.6
    fling_clearance: float = 0.1
    fling_lift_tries: int = 1
    fling_max_height: float = 1.3
    fling_stretch: float = 0.9
    fling_max_width: float = 1.4
    fling_forward: float = 0.5
    fling_back: float = 0.5
    fling_reach: str = "flat"
    fling_centre: bool = True


@dataclass(frozen=True)
class RackConfig:
    """A hanging rack: a vertical post and a horizontal rod, both capsules.

    The cloth meets colliders with its particles (mesh vertices), so the rod must be thicker
    than the gaps between them: radius + particle radius at least 0.7 x the garments' edge
    length (``GarmentSim`` raises otherwise; the default 2 cm rod suits the default resolution,
    tiny garments need about 3.5 cm).

    Attributes:
        rod_height: height of the rod's axis above the table, m.
        rod_y: y of the rod's axis, m (the rod runs along x, centred on x = 0).
        rod_length: m. rod_radius: m. post_radius: m.
        friction: cloth-rack friction coefficient (the rod's surface: about 0.3-0.5 for
            lacquered wood or steel on cotton, 1 or more for a rubber-coated rod); None:
            ``cloth.friction``, as on the table.
    """

    rod_height: float = 1.1
    rod_y: float = 0.45
    rod_length: float = 1.0
    rod_radius: float = 0.02
    post_radius: float = 0.02
    friction: float | None = None


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator reads.

    Attributes:
        device: Warp device, ``"cpu"``, ``"cuda:0"`` or ``"auto"`` (a GPU if there is one).
        scale: internal units per metre (100: Newton VBD runs at centimetre scale).
        fps: frames per second; primitives and settling count in frames.
        substeps: solver steps per frame.
        iterations: VBD iterations per step.
        world_spacing: distance between neighbouring worlds in the shared scene, m (each world
            is one garment; worlds are spaced apart so they never touch).
        settle_speed: settling stops once every particle is slower than this, m/s.
        settle_frames: settling stops after this many frames in any case.
        explode_speed: a world whose particles move faster than this is reported diverged, m/s.
        cloth, gripper, rack, camera: see their classes; ``rack=None`` leaves the rack out.
    """

    device: str = "cpu"
    scale: float = 100.0
    fps: float = 60.0
    substeps: int = 10
    iterations: int = 10
    world_spacing: float = 5.0
    settle_speed: float = 0.05
    settle_frames: int = 120
    explode_speed: float = 30.0
    cloth: ClothConfig = field(default_factory=ClothConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    rack: RackConfig | None = None
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self):
        positive = (
            "scale",
            "fps",
            "substeps",
            "iterations",
            "world_spacing",
            "settle_speed",
            "settle_frames",
            "explode_speed",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"sim config {name}={getattr(self, name)!r} must be > 0")
        c = self.cloth
        choices = {  # setting: (its value, the valid ones)
            "cloth.self_contact_detection": (
                c.self_contact_detection,
                SELF_CONTACT_DETECTIONS,
            ),
            "cloth.self_contact_truncation": (
                c.self_contact_truncation,
                ("colour", "own_colour", "iteration"),
            ),
            "gripper.grasp": (self.gripper.grasp, GRASP_RULES),
            "gripper.fling_reach": (self.gripper.fling_reach, FLING_REACHES),
        }
        if c.friction < 0 or (c.self_friction is not None and not c.self_friction > 0):
            raise ValueError(
                f"sim config cloth.friction={c.friction!r} must be >= 0 and "
                f"cloth.self_friction={c.self_friction!r} > 0 or null (Newton mixes the "
                "cloth's and the table's friction by their geometric mean, so a frictionless "
                "cloth would make the table frictionless too)"
            )
        if self.rack is not None and self.rack.friction is not None and not self.rack.friction >= 0:
            raise ValueError(f"sim config rack.friction={self.rack.friction!r} must be >= 0")
        _check_count("cloth.self_contact_projection_passes", c.self_contact_projection_passes, 0)
        _check_count("gripper.fling_lift_tries", self.gripper.fling_lift_tries, 0)
        if c.self_friction_load is not None and not (
            c.self_friction_load >= 0 and (c.self_contact_lists or not c.self_contact)
        ):
            raise ValueError(
                f"sim config cloth.self_friction_load={c.self_friction_load!r} must be >= 0 "
                "or null, and needs cloth.self_contact_lists=true (the cap lives in the "
                "contact lists' force launch; set it null to run Newton's kernels)"
            )
        if not c.friction_epsilon > 0:
            raise ValueError(
                f"sim config cloth.friction_epsilon={c.friction_epsilon!r} must be > 0 (m/s)"
            )
        for name, (value, valid) in choices.items():
            if value not in valid:
                raise ValueError(
                    f"sim config {name}={value!r}: valid are " + ", ".join(repr(v) for v in valid)
                )
        for name in (
            "self_contact_detection_interval",
            "self_contact_vertex_buffer",
            "self_contact_edge_buffer",
        ):
            _check_count(f"cloth.{name}", getattr(c, name), 1)
        for name in (
            "self_contact",
            "self_contact_lists",
            "self_contact_rebuild_bvh",
            "color_bending",
        ):
            if not isinstance(getattr(c, name), bool):
                raise ValueError(
                    f"sim config cloth.{name}={getattr(c, name)!r} must be true or false"
                )
        if not 0 < c.self_contact_redetect < 1:
            raise ValueError(
                f"sim config cloth.self_contact_redetect={c.self_contact_redetect!r} must be "
                "in (0, 1) (a share of the motion budget; at 1 no step would reach it)"
            )
        if c.self_contact_gap < 0:
            raise ValueError(
                f"sim config cloth.self_contact_gap={c.self_contact_gap!r} must be >= 0"
            )
        if c.self_contact_margin <= 0 or c.particle_radius <= 0:
            raise ValueError("sim config cloth.self_contact_margin and particle_radius must be > 0")

    @property
    def frame_dt(self) -> float:
        return 1.0 / self.fps

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> SimConfig:
        """Builds a config from nested plain values (e.g. a Hydra ``sim`` group); unknown keys
        raise ValueError naming them and the valid ones."""
        values = dict(values or {})
        nested = {
            "cloth": ClothConfig,
            "gripper": GripperConfig,
            "rack": RackConfig,
            "camera": CameraConfig,
        }
        out = {}
        for key, value in values.items():
            if key in nested:
                if value is None and key == "rack":
                    out[key] = None
                    continue
                out[key] = _build(nested[key], dict(value), f"sim.{key}")
            else:
                out[key] = value
        return _build(cls, out, "sim")


def _build(cls, values: dict[str, Any], where: str):
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"unknown {where} setting(s) {unknown}: valid are {sorted(names)}")
    return cls(**values)


def _check_count(name: str, value, low: int) -> None:
    """Refuses a setting that must be a whole number (not a bool) of at least ``low``."""
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
        raise ValueError(f"sim config {name}={value!r} must be an int >= {low}")

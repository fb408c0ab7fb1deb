"""``GarmentSim``: many garments, one Newton world each, stepped together.

Each garment is a VBD cloth (Newton's vertex block descent solver, self-contact on) lying on a
table (the ground plane), optionally beside a rack. Grippers are kinematic particle attachments:
grasping at a point takes the particles near it off the solver (``ParticleFlags.ACTIVE`` cleared)
and a Warp kernel moves them along the gripper's path every substep; releasing hands them back.

All public positions are metres in each world's own frame (the table's centre at the origin,
z up); internally the solver runs at centimetre scale and the worlds sit side by side.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
from dataclasses import dataclass

import newton
import numpy as np
import warp as wp

from ugm.garments import Garment
from ugm.sim import _kernels
from ugm.sim._build import ClothBuilder
from ugm.sim._vbd import TruncatingVBD
from ugm.sim.camera import Observation, TopDownCamera
from ugm.sim.config import SimConfig

__all__ = ["ActionResult", "GarmentSim", "Move"]

_ACTIVE = int(newton.ParticleFlags.ACTIVE)
_SELF_CONTACT = newton.solvers.SolverBase.CollisionSlot.SOFT_SELF_CONTACT
_DETECTION = {  # when in a step self-contact detection runs
    "once": newton.solvers.SolverBase.CollisionFrequencyType.PRE_INIT,
    "twice": newton.solvers.SolverBase.CollisionFrequencyType.PRE_POST_INIT,
    "iterations": newton.solvers.SolverBase.CollisionFrequencyType.ITERATIONS,
    "moved": newton.solvers.SolverBase.CollisionFrequencyType.ITERATIONS,  # and only if moved
}
GRAVITY = 9.81  # m/s^2, along -z
_MAX_ARMS = 2
_MAX_PATH_FRAMES = 4096  # longest gripper path of one primitive, frames
# build each world with ClothBuilder (numpy bending edges and colouring graph) from numpy
# vertices; False: Newton's own ModelBuilder from lists, as every world was built before b4c8967
# (the same model, element for element: tests/test_sim.py compares the two)
_FAST_BUILD = True


@dataclass
class ActionResult:
    """What one primitive did in one world.

    Attributes:
        valid: the action ran; False when it was refused or the world diverged.
        reason: why not, e.g. ``"arm 0 pick point is 0.31 m from the cloth"``.
        frames: frames simulated for it (including settling).
        pick: (A, 3) float32 where each arm grasped, m (``None`` if nothing was grasped).
        place: (A, 3) float32 where each arm released, m (the end of the gripper path).
        measured: what the primitive measured on the way (e.g. a fling's ``lowest_point``, m,
            and ``stretch``, the grippers' distance over the grasped points' flat distance).
    """

    valid: bool
    reason: str = ""
    frames: int = 0
    pick: np.ndarray | None = None
    place: np.ndarray | None = None
    measured: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class Move:
    """One world's grasp, gripper path, release and settling, as :meth:`GarmentSim.play` runs
    it; made by :meth:`GarmentSim.pick_place_move`, :meth:`~GarmentSim.drop_move` or
    :meth:`~GarmentSim.random_pick_place_move`.

    Attributes:
        kind: what the move is (``"pick_place"``, ``"drop"``), for the caller's records.
        pick: (A, 3) grasp points, m, A = 1 or 2 arms.
        path: (F + 1, A, 3) gripper positions at the F frame boundaries of the motion, m.
        settle_frames: at most this many frames of settling after the release.
    """

    kind: str
    pick: np.ndarray
    path: np.ndarray
    settle_frames: int


@contextlib.contextmanager
def _cyclic_gc_paused():
    """Python's cycle collector off for a while (reference counting still frees memory).
    Newton's ``ModelBuilder`` allocates millions of small lists, and the collections they
    trigger were 28% of a 64-top build (20.9 -> 14.8 s, 2-core CPU)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


class GarmentSim:
    """Simulates ``garments``, one world each, all starting flat.

    Args:
        garments: the garments, one world each.
        device: Warp device (``"cpu"``, ``"cuda:0"``, or ``"auto"``: the first GPU if there is
            one); overrides ``config.device``.
        config: a ``SimConfig`` or its plain-dict form (e.g. the Hydra ``sim`` group).
        graphs: step each frame from a graph recorded at its first use (a CUDA graph on a
            GPU, Warp's recorded launches on the CPU: the same trajectory, less launch cost);
            ``None`` (the default) wherever it works (``moved`` detection on a GPU needs
            conditional graph nodes, CUDA 12.4), ``False`` launch by launch, ``True`` always.
    """

    def __init__(
        self,
        garments: list[Garment],
        *,
        device: str | None = None,
        config=None,
        graphs: bool | None = None,
    ):
        with _cyclic_gc_paused():
            self._build(garments, device=device, config=config, graphs=graphs)

    def _build(
        self, garments: list[Garment], *, device: str | None, config, graphs: bool | None
    ) -> None:
        if not garments:
            raise ValueError("GarmentSim needs at least one garment")
        cfg = config if isinstance(config, SimConfig) else SimConfig.from_dict(config)
        if device is not None:
            cfg = dataclasses.replace(cfg, device=device)
        if cfg.device == "auto":
            cfg = dataclasses.replace(cfg, device="cuda:0" if wp.is_cuda_available() else "cpu")
        if cfg.rack is not None:
            _check_rod(cfg.rack.rod_radius, cfg.cloth.particle_radius, garments)
        self.config = cfg
        self.device = cfg.device
        self.garments = list(garments)
        self.world_count = len(self.garments)
        S = cfg.scale
        cols = math.ceil(math.sqrt(self.world_count))
        self.world_offsets = np.array(
            [
                [(w % cols) * cfg.world_spacing, (w // cols) * cfg.world_spacing, 0.0]
                for w in range(self.world_count)
            ]
        )
        sizes = [len(g.vertices) for g in self.garments]
        self._starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        # every world's flat rest state in the shared scene, internal units: (P, 3)
        self._scene_rest = np.concatenate(
            [
                (g.vertices.astype(np.float64) + [0.0, 0.0, cfg.cloth.particle_radius] + o) * S
                for g, o in zip(self.garments, self.world_offsets, strict=True)
            ]
        ).astype(np.float32)

        c = cfg.cloth
        # cloth-shape friction is Newton's geometric mean of the cloth's and the shape's
        # coefficients; self-contact uses the cloth's alone
        self_friction = c.friction if c.self_friction is None else c.self_friction

        def shape_mu(friction: float) -> float:  # a shape's mu giving this cloth-shape friction
            return friction**2 / self_friction if friction else 0.0

        def new_builder(builder_type=newton.ModelBuilder) -> newton.ModelBuilder:
            builder = builder_type(gravity=(0.0, 0.0, -GRAVITY * S))
            builder.default_shape_cfg.ke = c.contact_ke
            builder.default_shape_cfg.kd = c.contact_kd
            builder.default_shape_cfg.mu = shape_mu(c.friction)
            return builder

        rack_friction = None if cfg.rack is None else cfg.rack.friction
        rack_mu = shape_mu(c.friction if rack_friction is None else rack_friction)

        builder = new_builder()
        for w, g in enumerate(self.garments):
            # one builder per world, coloured on its own (a world's particles never touch
            # another's): Newton merges the colour groups, in time linear in the worlds
            world = new_builder(ClothBuilder if _FAST_BUILD else newton.ModelBuilder)
            pts = self._scene_rest[self._starts[w] : self._starts[w + 1]]
            world.add_cloth_mesh(
                pos=wp.vec3(0.0, 0.0, 0.0),
                rot=wp.quat_identity(),
                scale=1.0,
                vel=wp.vec3(0.0, 0.0, 0.0),
                vertices=pts if _FAST_BUILD else [wp.vec3(*p) for p in pts],
                indices=g.faces.reshape(-1) if _FAST_BUILD else g.faces.reshape(-1).tolist(),
                density=c.density,
                tri_ke=c.stretch_ke,
                tri_ka=c.shear_ka,
                tri_kd=c.stretch_kd,
                edge_ke=c.bend_ke,
                edge_kd=c.bend_kd,
                particle_radius=c.particle_radius * S,
            )
            if cfg.rack is not None:
                self._add_rack(world, self.world_offsets[w], mu=rack_mu)
            world.color(include_bending=c.color_bending)
            builder.add_world(world)
        builder.add_ground_plane()
        self.model = builder.finalize(device=self.device)
        self.model.soft_contact_ke = c.contact_ke
        self.model.soft_contact_kd = c.contact_kd
        self.model.soft_contact_mu = self_friction
        self.model.edge_rest_angle.zero_()  # the flat state is the bending rest shape
        pipeline = newton.CollisionPipeline(self.model, soft_contact_gap=c.particle_radius * S)
        self.solver = TruncatingVBD(
            self.model,
            truncation=c.self_contact_truncation,
            contact_lists=c.self_contact_lists,
            projection_passes=c.self_contact_projection_passes,
            floor_z=0.0 if c.self_contact_table_plane else None,
            friction_load_cap=(
                None if c.self_friction_load is None else c.self_friction_load * GRAVITY * S
            ),
            iterations=cfg.iterations,
            friction_epsilon=c.friction_epsilon * S,
            particle_enable_self_contact=c.self_contact,
            particle_self_contact_margin=c.self_contact_margin * S,
            particle_self_contact_gap=c.self_contact_gap * S,
            particle_vertex_contact_buffer_size=c.self_contact_vertex_buffer,
            particle_edge_contact_buffer_size=c.self_contact_edge_buffer,
            collision_pipeline=pipeline,
            collision_frequency_type={_SELF_CONTACT: _DETECTION[c.self_contact_detection]},
            collision_frequency={_SELF_CONTACT: c.self_contact_detection_interval},
            redetect_fraction=(
                c.self_contact_redetect if c.self_contact_detection == "moved" else None
            ),
        )
        self._state_0, self._state_1 = self.model.state(), self.model.state()
        self._control = self.model.control()
        self._flags_rest = self.model.particle_flags.numpy().copy()

        P = self.model.particle_count
        self._grasp_slot = wp.full(P, -1, dtype=wp.int32, device=self.device)
        self._grasp_offset = wp.zeros(P, dtype=wp.vec3, device=self.device)
        self._held = np.zeros(P, dtype=bool)  # held by a gripper since the last reset
        # host mirrors of the gripper state, uploaded whole when a grasp, release or path changes
        self._slot_host = np.full(P, -1, dtype=np.int32)  # (P,) gripper slot, -1: free
        self._offset_host = np.zeros((P, 3), dtype=np.float32)  # (P, 3) from the gripper
        # gripper paths in the shared scene, internal units: (frames + 1, W * MAX_ARMS, 3)
        self._path_host = np.zeros(
            (_MAX_PATH_FRAMES + 1, self.world_count * _MAX_ARMS, 3), dtype=np.float32
        )
        self._path = wp.zeros(
            (_MAX_PATH_FRAMES + 1, self.world_count * _MAX_ARMS), dtype=wp.vec3, device=self.device
        )
        self._frame_host = np.zeros(self.world_count, dtype=np.int32)  # (W,) path frame
        self._last_frame_host = np.zeros(self.world_count, dtype=np.int32)  # (W,) its last
        self._frame = wp.zeros(self.world_count, dtype=wp.int32, device=self.device)
        self._last_frame = wp.zeros(self.world_count, dtype=wp.int32, device=self.device)
        self._driven_host = np.zeros(self.world_count, dtype=np.int64)  # (W,) frames of its path
        self._stop_on_cloth = np.zeros(self.world_count, dtype=bool)  # (W,) see _hold_above_cloth
        # One frame of substeps is captured once as a graph and replayed (every array it touches
        # keeps its address): a CUDA graph on a GPU, Warp's recorded launches replayed in C++ on
        # the CPU (the same trajectories, bit for bit, without Python's cost of each launch:
        # 36 -> 23 ms a substep for a tiny top, docs/benchmarks.md). With an odd substep count
        # the state swap would not line up, so such a config steps without a graph. Detection
        # "moved" records its detections as conditional nodes (on a GPU they need a driver with
        # conditional graph nodes, CUDA 12.4; without one it steps launch by launch): an H100
        # stepped one top in 50 ms a frame from the graph against 305 without it, 64 tops in
        # 1,231 against 1,248 (docs/benchmarks.md).
        self._graphs: dict[bool, object] = {}
        if graphs and cfg.substeps % 2:
            raise ValueError(
                f"graphs=True needs an even substep count (substeps={cfg.substeps}):"
                " a frame's state swap must end where it began"
            )
        if graphs is None:
            graphs = (
                wp.get_device(self.device).is_cpu
                or c.self_contact_detection != "moved"
                or wp.is_conditional_graph_supported()
            )
        self._use_graphs = graphs and cfg.substeps % 2 == 0
        self.diverged = np.zeros(self.world_count, dtype=bool)
        self._speeds = np.zeros(self.world_count)  # largest particle speed per world, m/s
        self._diverged_reason = [""] * self.world_count
        self._camera: TopDownCamera | None = None
        self.frames_simulated = 0
        self.frame_callbacks: list = []
        """Called as ``callback(sim)`` after every simulated frame (e.g. to record a rollout)."""

    # ----------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Every garment back to its flat rest state, at rest, released, healthy."""
        for state in (self._state_0, self._state_1):
            state.particle_q.assign(self._scene_rest)
            state.particle_qd.zero_()
        self.model.particle_flags.assign(self._flags_rest)
        self._slot_host[:] = -1
        self._upload_grasps()
        self._held[:] = False
        self.diverged[:] = False
        self._diverged_reason = [""] * self.world_count

    def held_particles(self) -> list[np.ndarray]:
        """Per world, a (V_w,) bool array: the particles a gripper held since the last
        :meth:`reset` (or :meth:`set_positions` of that world). Their motion was prescribed,
        not simulated (e.g. to leave them out of ``metrics.layer_order``)."""
        return [
            self._held[self._starts[w] : self._starts[w + 1]].copy()
            for w in range(self.world_count)
        ]

    def positions(self) -> list[np.ndarray]:
        """Particle positions of each world: a list of (V_w, 3) float32 arrays, metres."""
        q = self._state_0.particle_q.numpy().astype(np.float64) / self.config.scale
        return [
            (q[self._starts[w] : self._starts[w + 1]] - self.world_offsets[w]).astype(np.float32)
            for w in range(self.world_count)
        ]

    def set_positions(self, positions: list[np.ndarray | None]) -> None:
        """Puts each world's particles at ``positions[w]`` (a (V_w, 3) array, metres, the world's
        own frame), at rest, released and healthy; a ``None`` entry leaves that world as it is.
        E.g. to restore a saved initial state."""
        if len(positions) != self.world_count:
            raise ValueError(
                f"positions must have one entry per world ({self.world_count}), got {len(positions)}"
            )
        S = self.config.scale
        q = self._state_0.particle_q.numpy().copy()
        flags = self.model.particle_flags.numpy().copy()
        for w, p in enumerate(positions):
            if p is None:
                continue
            p = np.asarray(p, dtype=np.float64)
            sl = slice(int(self._starts[w]), int(self._starts[w + 1]))
            if p.shape != (sl.stop - sl.start, 3) or not np.all(np.isfinite(p)):
                raise ValueError(
                    f"positions[{w}] must be a finite ({sl.stop - sl.start}, 3) array, "
                    f"got shape {p.shape}"
                )
            q[sl] = (p + self.world_offsets[w]) * S
            flags[sl], self._slot_host[sl] = self._flags_rest[sl], -1
            self._held[sl] = False
            self.diverged[w], self._diverged_reason[w] = False, ""
        for state in (self._state_0, self._state_1):
            qd = state.particle_qd.numpy().copy()
            for w, p in enumerate(positions):
                if p is not None:
                    qd[int(self._starts[w]) : int(self._starts[w + 1])] = 0.0
            state.particle_q.assign(q.astype(np.float32))
            state.particle_qd.assign(qd)
        self.model.particle_flags.assign(flags)
        self._upload_grasps()

    def velocities(self) -> list[np.ndarray]:
        """Particle velocities of each world: a list of (V_w, 3) float32 arrays, m/s."""
        qd = self._state_0.particle_qd.numpy() / self.config.scale
        return [qd[self._starts[w] : self._starts[w + 1]].copy() for w in range(self.world_count)]

    def observe(
        self, n_points: int, *, seed: int = 0, worlds: list[int] | None = None
    ) -> list[Observation]:
        """Top-down partial point cloud of each world (or of ``worlds`` only, in that order),
        with traced vertex ids; ``seed`` as for :meth:`TopDownCamera.observe`."""
        if self._camera is None:
            self._camera = TopDownCamera(self.config.camera, device=self.device)
        worlds = range(self.world_count) if worlds is None else [int(w) for w in worlds]
        if any(not 0 <= w < self.world_count for w in worlds):
            raise ValueError(f"worlds must lie in [0, {self.world_count}), got {list(worlds)}")
        q = self.positions()
        return self._camera.observe(
            [q[w] for w in worlds],
            [self.garments[w].faces for w in worlds],
            n_points,
            seed=seed,
            worlds=worlds,
        )

    # ------------------------------------------------------------------------ primitives
    def step(self, frames: int = 1) -> None:
        """Advances every world by ``frames`` frames, grippers released."""
        for _ in range(frames):
            self._step_frame()

    def settle(self, *, max_frames: int | None = None) -> int:
        """Steps until every healthy world's particles are slower than ``settle_speed`` (or
        ``max_frames``, default ``config.settle_frames``); returns the frames stepped."""
        limit = self.config.settle_frames if max_frames is None else max_frames
        for frame in range(limit):
            self._step_frame()
            if np.all(self._speeds[~self.diverged] < self.config.settle_speed):
                return frame + 1
        return limit

    def pick_place(
        self,
        pick,
        place,
        *,
        lift_height: float | None = None,
        speed: float | None = None,
        settle: bool = True,
        active=None,
    ) -> list[ActionResult]:
        """Grasp at ``pick``, lift, carry over to ``place``, lower, release, settle. The
        lowering stops early where the carried cloth meets cloth under it (a crumpled garment
        hanging from the grasp lands before the gripper does), as a robot's gripper stops on
        contact, never pressing cloth through cloth.

        Args:
            pick, place: (W, A, 3) points in metres, A = 1 or 2 arms.
            lift_height: above the higher of pick and place, m (default from config).
            speed: gripper speed, m/s (default from config).
            settle: settle after releasing.
            active: (W,) bool, the worlds that act (default all); the others are left alone
                (their grippers stay open; their results say so) while the scene steps.
        """
        pick = self._points(pick, "pick")
        place = self._points(place, "place", arms=pick.shape[1])
        q = self.positions()
        waypoints = self._pick_place_waypoints(range(self.world_count), pick, place, q, lift_height)
        return self._grasp_move_release(pick, waypoints, speed=speed, settle=settle, active=active)

    def _pick_place_waypoints(self, worlds, pick, place, q, lift_height) -> list[np.ndarray]:
        """The corners of a pick-and-place path ((n, A, 3) each, m) of ``worlds`` from their
        ``pick`` to ``place`` points ((n, A, 3), m), ``q`` their positions ((V_w, 3) each, m):
        up, across, down onto the cloth there."""
        place = np.stack(
            [
                self._lowered_onto_cloth(w, p, to, q_w)
                for w, p, to, q_w in zip(worlds, pick, place, q, strict=True)
            ]
        )
        lift = self.config.gripper.lift_height if lift_height is None else lift_height
        top = np.maximum(pick[..., 2], place[..., 2])[..., None] + lift
        return [pick, _with_z(pick, top), _with_z(place, top), place]

    def fling(self, pick, *, settle: bool = True, active=None) -> list[ActionResult]:
        """Two-arm fling as a robot does it (FlingBot, Cloth Funnels), scaled to each garment:

        1. grasp both points and lift them straight up until the garment hangs free of the
           table: to its hanging length (the farthest flat point from the line between the
           grasped points) plus ``gripper.fling_clearance``, at most ``fling_max_height``;
        2. stretch it taut: the grippers move apart to ``fling_stretch`` x the grasped points'
           flat distance (at most ``fling_max_width``), then hold; if the garment's lowest
           point is still below ``fling_clearance`` (a crumpled garment hangs longer than it
           lies flat), lift on by the difference, at most ``fling_lift_tries`` times and to
           ``fling_max_height``;
        3. fling forward by ``fling_forward`` x the hanging length (``fling_reach``: the flat
           one, or as measured once lifted), towards the side of the grasp line where most of
           the cloth lay, so that the face that was up stays up;
        4. pull back by ``fling_back`` x the same length while lowering to the table, so the
           cloth lays down ahead of the grippers, centred near where it was grasped (lowering
           no further where the carried cloth meets the cloth laid under it, as
           :meth:`pick_place`); release, settle.

        With ``gripper.fling_centre`` the grippers carry the garment, once it hangs free (2),
        to the table's centre before the swing, so that it is laid down centred there.

        The swing (3, 4) runs at ``fling_froude`` x sqrt(g x hanging length), at most
        ``fling_speed`` (the worlds move in lockstep: the largest garment sets the speed).

        Args:
            pick: (W, 2, 3) grasp points, m (points on the cloth's surface, e.g. observed ones).
            settle: settle after releasing.
            active: (W,) bool, the worlds that act (default all), as for :meth:`pick_place`.

        Returns:
            Per world an :class:`ActionResult` whose ``measured`` holds ``hang_length`` (m),
            ``lift_height`` (m), ``lowest_point`` (the lowest free particle once stretched, m),
            ``stretch`` (the grippers' distance over the grasped points' flat distance),
            ``reach`` (the length that sized the swing, m) and ``swing_speed`` (m/s).
        """
        g = self.config.gripper
        pick = self._points(pick, "pick", arms=2)
        q = self.positions()
        valid, reasons = self._pick_validity(pick, q)
        acting = self._active(active) & valid
        plans = [self._fling_plan(w, pick[w], q[w]) for w in range(self.world_count)]
        hang = max((plans[w]["hang_length"] for w in np.flatnonzero(acting)), default=0.5)
        swing_speed = min(g.fling_speed, g.fling_froude * math.sqrt(GRAVITY * hang))
        lifted = np.array([p["lifted"] for p in plans])
        spread = np.array([p["spread"] for p in plans])
        slot = self._grasp(pick, q, acting)
        frames = self._drive(pick, [pick, lifted, spread, spread], g.speed, acting)
        # still on the table (a crumpled garment hangs longer than it lies, and cloth resting
        # on the table rises only as far as the grippers do): lift on, up to the highest the
        # grippers go
        lowest = self._lowest_free(slot)
        raised = spread.copy()
        for _ in range(g.fling_lift_tries):
            higher = raised.copy()
            higher[..., 2] = np.minimum(
                raised[..., 2] + np.maximum(g.fling_clearance - lowest, 0.0)[:, None],
                g.fling_max_height,
            )
            if not np.any(acting & (higher[:, 0, 2] > raised[:, 0, 2] + 1e-3)):
                break
            frames += self._drive(raised, [raised, higher, higher], g.speed, acting)
            raised, lowest = higher, self._lowest_free(slot)
        for w in np.flatnonzero(acting):
            plans[w]["lowest_point"] = float(lowest[w])
            plans[w]["lift_height"] = float(raised[w, 0, 2])
            if g.fling_reach == "hanging":  # the swing sized by how far it hangs now
                plans[w].update(self._swing(plans[w], raised[w, 0, 2] - lowest[w]))
            for key in ("spread", "carried", "forward"):
                plans[w][key] = [[*p[:2], raised[w, 0, 2]] for p in plans[w][key]]
        spread = np.array([p["spread"] for p in plans])
        carried = np.array([p["carried"] for p in plans])
        if g.fling_centre and acting.any():  # hanging free now: carried to the table's centre
            hanging = float((raised[:, 0, 2] - lowest)[acting].max())
            speed = self._carry_speed(spread, carried, hanging, acting)
            frames += self._drive(spread, [spread, carried, carried], speed, acting)
        forward = np.array([p["forward"] for p in plans])
        laid = np.array([p["laid"] for p in plans])
        frames += self._drive(carried, [carried, forward, laid], swing_speed, acting)
        frames += self._release(settle=settle)
        results = self._results(pick, laid, valid, reasons, frames, active=acting)
        for w in np.flatnonzero(acting):
            if results[w].valid:
                keep = ("hang_length", "lift_height", "lowest_point", "stretch", "reach")
                results[w].measured = {k: float(plans[w][k]) for k in keep}
                results[w].measured["swing_speed"] = float(swing_speed)
        return results

    def _carry_speed(self, start, end, hang: float, acting: np.ndarray) -> float:
        """Speed, m/s, of the carry from ``start`` to ``end`` ((W, 2, 3), m) of a garment hanging
        ``hang`` m below the grippers: as fast as lets it last a whole number of the garment's
        swing periods, at most ``gripper.speed`` (a sheet hanging from its top edge swings as a
        rod, period 2 pi sqrt(2 hang / 3 g)), so that it arrives without swinging, as a
        crane's load does."""
        g = self.config.gripper
        longest = float(np.linalg.norm((end - start)[acting], axis=-1).max())
        period = 2 * math.pi * math.sqrt(2 * max(hang, 0.01) / (3 * GRAVITY))
        swings = max(1, math.ceil(longest / (g.speed * period)))
        return max(longest / (swings * period), 1e-3)

    def _lowest_free(self, slot: np.ndarray) -> np.ndarray:
        """(W,) height of each world's lowest particle not held by a gripper, m."""
        q = self.positions()
        out = np.zeros(self.world_count)
        for w in range(self.world_count):
            free = slot[self._starts[w] : self._starts[w + 1]] < 0
            out[w] = q[w][free, 2].min() if free.any() else 0.0
        return out

    def _fling_plan(self, w: int, pick: np.ndarray, q: np.ndarray) -> dict:
        """World ``w``'s fling waypoints ((2, 3) each, m) and sizes, from the grasped points'
        places on the flat garment; see :meth:`fling`."""
        g, garment = self.config.gripper, self.garments[w]
        flat = garment.vertices.astype(np.float64)
        grasped_flat = []
        for p in pick:
            tri, _, bary = _closest_on_mesh(q, garment.faces, p)
            grasped_flat.append(bary @ flat[garment.faces[tri]])
        a, b = grasped_flat[0][:2], grasped_flat[1][:2]
        flat_width = float(np.linalg.norm(b - a))
        hang = float(_distance_to_segment(flat[:, :2], a, b).max())
        width = min(g.fling_stretch * flat_width, g.fling_max_width)
        h = min(hang + g.fling_clearance, g.fling_max_height)
        mid = pick[:, :2].mean(axis=0)
        axis = pick[1, :2] - pick[0, :2]
        axis = axis / (np.linalg.norm(axis) + 1e-9)
        ahead = np.array([-axis[1], axis[0]])
        ahead = ahead if ahead @ (q[:, :2].mean(axis=0) - mid) >= 0 else -ahead
        ends = [mid - axis * width / 2, mid + axis * width / 2]
        swing_ends = ends  # where the swing starts: where the garment was stretched, or
        if g.fling_centre:  # where the laid cloth (hang long, ahead of where the grippers end,
            # fling_back x hang behind the grasp line) is centred on the table's centre
            swing_ends = [e - mid + ahead * (g.fling_back * hang - hang / 2) for e in ends]
        plan = {
            "hang_length": hang,
            "lift_height": h,
            "stretch": width / max(flat_width, 1e-9),
            "lifted": [[*pick[k, :2], h] for k in range(2)],
            "spread": [[*ends[k], h] for k in range(2)],
            "carried": [[*swing_ends[k], h] for k in range(2)],
            "ends": swing_ends,
            "ahead": ahead,
        }
        return plan | self._swing(plan, hang)

    def _swing(self, plan: dict, reach: float) -> dict:
        """A fling plan's swing waypoints ((2, 3) each, m) for a garment hanging ``reach`` m
        below the grippers: forward by ``fling_forward x reach`` at the lift height, back to
        ``fling_back x reach`` behind the grasp line at the table; ``reach`` is kept."""
        g, h = self.config.gripper, plan["lift_height"]
        ends, ahead = plan["ends"], plan["ahead"]
        low = 2 * self.config.cloth.particle_radius + g.grasp_depth
        return {
            "reach": float(reach),
            "forward": [[*(ends[k] + g.fling_forward * reach * ahead), h] for k in range(2)],
            "laid": [[*(ends[k] - g.fling_back * reach * ahead), low] for k in range(2)],
        }

    def drop(self, *, height: float = 1.0, seed=0, settle: bool = True) -> list[ActionResult]:
        """Lift each garment by a random top-surface point to ``height`` (m above the table),
        release it, let it fall and settle.

        ``seed``: one int (world ``w`` draws from ``[seed, w]``) or one int per world (world
        ``w`` draws from ``[seed[w]]`` alone, so its state does not depend on its index)."""
        q = self.positions()
        pick = np.stack([_drop_pick(q[w], self._world_rng(seed, w)) for w in range(len(q))])
        return self._grasp_move_release(
            pick,
            _drop_waypoints(pick, height),
            speed=None,
            settle=settle,
            extra_settle_frames=self._fall(height),
        )

    def _fall(self, height: float) -> int:
        """Frames a garment dropped from ``height`` (m) takes to land, with margin."""
        return math.ceil(2.0 * math.sqrt(2.0 * height / GRAVITY) * self.config.fps)

    def random_deform(self, k: int, *, seed=0, settle: bool = True) -> list[ActionResult]:
        """``k`` random one-arm pick-and-place moves per world, as in the paper's self-play:
        pick a random keypoint; place it on a random point of the cloth at least 0.3 m away,
        or shift it by 0.1-0.5 m in a random direction. ``seed``: as for :meth:`drop`."""
        results = [ActionResult(True) for _ in range(self.world_count)]
        for move in range(k):
            q = self.positions()
            pick, place = np.zeros((2, self.world_count, 1, 3))
            for w in range(self.world_count):
                pick[w], place[w] = self._random_pick_place(w, q[w], self._world_rng(seed, w, move))
            for w, r in enumerate(self.pick_place(pick, place, settle=settle)):
                frames = results[w].frames + r.frames
                if not results[w].valid:
                    results[w].frames = frames
                elif not r.valid:
                    results[w] = ActionResult(False, f"move {move}: {r.reason}", frames)
                else:  # the last move's points
                    results[w] = dataclasses.replace(r, frames=frames)
        return results

    def _random_pick_place(self, w: int, q: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
        """World ``w``'s random self-play move from its positions ``q`` ((V, 3), m): the pick
        ((1, 3), m) on a random keypoint, the place ((1, 3), m) on the table; see
        :meth:`random_deform`."""
        g = self.garments[w]
        names = sorted(g.keypoints)
        pick = q[g.keypoints[names[rng.integers(len(names))]]].astype(np.float64)
        place = np.zeros(3)
        far = np.flatnonzero(np.linalg.norm(q[:, :2] - pick[:2], axis=1) > 0.3)
        if len(far) and rng.random() < 0.5:
            place[:2] = q[rng.choice(far), :2]
        else:
            angle, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 0.5)
            place[:2] = pick[:2] + dist * np.array([np.cos(angle), np.sin(angle)])
        place[2] = self.config.cloth.particle_radius
        return pick[None], place[None]

    # -------------------------------------------------- moves that run per world (play)
    def pick_place_move(
        self, w: int, pick, place, *, lift_height: float | None = None, speed: float | None = None
    ) -> Move:
        """World ``w``'s :meth:`pick_place` from ``pick`` to ``place`` ((A, 3), m), as a
        :class:`Move` for :meth:`play`; planned on the world's positions now."""
        pick = self._points(pick, "pick", per_world=False)
        place = self._points(place, "place", arms=len(pick), per_world=False)
        return self._pick_place_move(w, pick, place, self.positions()[w], lift_height, speed)

    def _pick_place_move(self, w, pick, place, q, lift_height=None, speed=None) -> Move:
        """:meth:`pick_place_move` of checked (A, 3) points, planned on world ``w``'s
        positions ``q`` ((V, 3), m)."""
        waypoints = self._pick_place_waypoints([w], pick[None], place[None], [q], lift_height)
        speed = self.config.gripper.speed if speed is None else speed
        path = _sample_path(waypoints, speed, self.config.frame_dt)[:, 0]
        return Move("pick_place", pick, path, self.config.settle_frames)

    def random_pick_place_move(self, w: int, *, rng: np.random.Generator) -> Move:
        """World ``w``'s random self-play pick-and-place (as one of :meth:`random_deform`'s),
        drawn from ``rng``, as a :class:`Move` for :meth:`play`."""
        q = self.positions()[w]
        pick, place = self._random_pick_place(w, q, rng)
        return self._pick_place_move(w, pick, place, q)

    def drop_move(self, w: int, *, height: float, rng: np.random.Generator) -> Move:
        """World ``w``'s :meth:`drop` from ``height`` (m), its grasp drawn from ``rng``, as a
        :class:`Move` for :meth:`play`."""
        pick = _drop_pick(self.positions()[w], rng)[None]  # (1, 1, 3)
        waypoints = _drop_waypoints(pick, height)
        path = _sample_path(waypoints, self.config.gripper.speed, self.config.frame_dt)
        return Move("drop", pick[0], path[:, 0], self.config.settle_frames + self._fall(height))

    def play(self, next_move, on_settled, *, lockstep: bool = False) -> int:
        """Runs a sequence of moves in every world, each world at its own pace: as soon as a
        world's move has settled (its particles slower than ``settle_speed``, or its
        ``settle_frames`` spent) it starts its next one while the others still move. Self-play
        uses it, so that no world waits for the slowest.

        Args:
            next_move: ``next_move(w)`` gives world ``w``'s next :class:`Move`, or ``None``
                when the world is done; asked at the start and after each of its moves.
            on_settled: ``on_settled(w, result)`` is called once a move of world ``w`` has
                settled (or was refused, or the world diverged), before ``next_move(w)`` is
                asked again: the moment to observe the world. ``result`` is an
                :class:`ActionResult` with ``frames`` (motion plus settling) and
                ``measured["settle_frames"]``.
            lockstep: start new moves only when every world's move has settled (as the
                primitives of all worlds at once do), for comparison.

        Returns:
            The frames simulated.
        """
        free, driving, settling, done = range(4)
        phase = np.full(self.world_count, free)
        moves: list[Move | None] = [None] * self.world_count
        motion_frames = np.zeros(self.world_count, dtype=np.int64)
        settle_frames = np.zeros(self.world_count, dtype=np.int64)
        frames = 0
        while True:
            finished: list[tuple[int, ActionResult]] = []
            idle = np.flatnonzero(phase == free)
            if len(idle) and (not lockstep or not np.any((phase == driving) | (phase == settling))):
                q = self.positions()  # nothing steps until the new moves start
                starting = []
                for w in idle:
                    move = next_move(int(w))
                    if move is None:
                        phase[w] = done
                        continue
                    refusal = self._pick_refusal(w, move.pick, q[w])
                    if refusal:
                        finished.append((w, ActionResult(False, refusal)))
                        continue
                    moves[w], motion_frames[w], settle_frames[w] = move, 0, 0
                    starting.append(w)
                if starting:
                    self._attach(starting, [moves[w].pick for w in starting], q)
                    self._load_paths(
                        starting, [moves[w].path for w in starting], stop_on_cloth=True
                    )
                    phase[starting] = driving
            for w, result in finished:
                on_settled(int(w), result)
            if np.all(phase == done):
                return frames
            self._step_frame(driving=True)
            frames += 1
            released, finished = [], []
            for w in np.flatnonzero((phase == driving) | (phase == settling)):
                move = moves[w]
                if phase[w] == driving:
                    motion_frames[w] += 1
                else:
                    settle_frames[w] += 1
                total = int(motion_frames[w] + settle_frames[w])
                if self.diverged[w]:
                    finished.append((w, ActionResult(False, self._diverged_reason[w], total)))
                elif phase[w] == driving and motion_frames[w] >= len(move.path) - 1:
                    released.append(w)
                elif phase[w] == settling and (
                    self._speeds[w] < self.config.settle_speed
                    or settle_frames[w] >= move.settle_frames
                ):
                    result = ActionResult(
                        True,
                        frames=total,
                        pick=move.pick.astype(np.float32),
                        place=move.path[-1].astype(np.float32),
                    )
                    result.measured["settle_frames"] = float(settle_frames[w])
                    finished.append((w, result))
            if released:
                self._release_worlds(released)
                phase[released] = settling
            for w, result in finished:
                phase[w] = free
                on_settled(int(w), result)

    def hang(
        self,
        pick,
        *,
        clearance: float = 0.15,
        drape: float = 0.5,
        settle: bool = True,
        active=None,
    ) -> list[ActionResult]:
        """Hang on the rack: grasp, lift above the rod, carry over its middle, lower on the far
        side until about ``drape`` of the garment's length hangs there, release, settle. Needs
        ``config.rack``.

        The grasped points are lifted on their own side of the rod (moved off the rod's line
        first where they lie under it), carried along the rod to its middle (the rod is
        ``rack.rod_length`` long: a garment carried over near an end, or past it, slides off or
        misses), then across it, so the cloth always falls over the rod.

        Args:
            pick: (W, A, 3) grasp points, m.
            clearance: how far above the rod the grasped points pass, m.
            drape: fraction of each garment's flat length (along y) lowered on the far side.
            active: (W,) bool, the worlds that act (default all), as for :meth:`pick_place`.
        """
        rack = self.config.rack
        if rack is None:
            raise ValueError("hang needs a rack: set sim config rack (e.g. RackConfig())")
        pick = self._points(pick, "pick")
        over = rack.rod_height + rack.rod_radius + clearance
        beside = rack.rod_radius + 0.06  # m, the grasped points' distance from the rod's axis in y
        side = np.where(pick[..., 1].mean(axis=1) <= rack.rod_y, 1.0, -1.0)[:, None]  # (W, 1)
        start_y = rack.rod_y - side * np.maximum(side * (rack.rod_y - pick[..., 1]), beside)
        above = _with_z(pick, np.full(pick.shape[:2] + (1,), over))
        above[..., 1] = start_y
        middle = above.copy()
        middle[..., 0] -= pick[..., 0].mean(axis=1, keepdims=True)  # the rod is centred on x = 0
        beyond = middle.copy()
        beyond[..., 1] = rack.rod_y + side * beside
        length = np.array([np.ptp(g.vertices[:, 1]) for g in self.garments])
        low = rack.rod_height - drape * length
        lowered = _with_z(beyond, np.broadcast_to(low[:, None, None], pick.shape[:2] + (1,)))
        # (lowered past the rod on purpose, the cloth over it: no stop on the cloth below)
        return self._grasp_move_release(
            pick,
            [pick, above, middle, beyond, lowered],
            speed=None,
            settle=settle,
            active=active,
            stop_on_cloth=False,
        )

    # ----------------------------------------------------------------------- internals
    def _add_rack(self, builder, offset: np.ndarray, *, mu: float) -> None:
        """The rack's post and rod in ``builder``'s world, their surfaces of friction ``mu``
        (Newton's shape coefficient)."""
        rack, S = self.config.rack, self.config.scale
        surface = builder.default_shape_cfg.copy()
        surface.mu = mu
        x0 = offset[0] - rack.rod_length / 2
        post = wp.transform(
            wp.vec3(*(np.array([x0, offset[1] + rack.rod_y, rack.rod_height / 2]) * S)),
            wp.quat_identity(),
        )
        builder.add_shape_capsule(
            -1,
            xform=post,
            radius=rack.post_radius * S,
            half_height=rack.rod_height / 2 * S,
            cfg=surface,
        )
        along_x = wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), math.pi / 2)
        rod = wp.transform(
            wp.vec3(*(np.array([offset[0], offset[1] + rack.rod_y, rack.rod_height]) * S)), along_x
        )
        builder.add_shape_capsule(
            -1,
            xform=rod,
            radius=rack.rod_radius * S,
            half_height=rack.rod_length / 2 * S,
            cfg=surface,
        )

    def _lowered_onto_cloth(
        self, w: int, pick: np.ndarray, place: np.ndarray, q: np.ndarray
    ) -> np.ndarray:
        """World ``w``'s ``place`` ((A, 3), m) with its height raised where cloth lies under
        it (``q``: the world's (V, 3) positions, m): a gripper lowers the cloth it carries
        onto what is there, never through it. The carried cloth reaches ``grasp_depth`` below
        the gripper; it stops a particle diameter above the cloth top."""
        g, r = self.config.gripper, self.config.cloth.particle_radius
        out = np.array(place, dtype=np.float64, copy=True)
        carried = np.zeros(len(q), dtype=bool)
        for a in range(pick.shape[0]):
            carried |= np.linalg.norm(q[:, :2] - pick[a, :2], axis=1) <= 2 * g.grasp_radius
        for a in range(place.shape[0]):
            below = ~carried & (np.linalg.norm(q[:, :2] - place[a, :2], axis=1) <= g.grasp_radius)
            if below.any():
                out[a, 2] = max(place[a, 2], q[below, 2].max() + g.grasp_depth + 2 * r)
        return out

    def _points(
        self, value, name: str, *, arms: int | None = None, per_world: bool = True
    ) -> np.ndarray:
        """``value`` as float64 grasp points: (W, A, 3) for every world, or (A, 3) for one
        world when not ``per_world``; A = 1 or 2 (or ``arms``), finite."""
        arr = np.asarray(value, dtype=np.float64)
        lead = (self.world_count,) if per_world else ()
        A = arr.shape[len(lead)] if arr.ndim == len(lead) + 2 else 0
        if (
            arr.shape[: len(lead)] != lead
            or arr.shape != (*lead, A, 3)
            or not (1 <= A <= _MAX_ARMS)
            or (arms is not None and A != arms)
        ):
            arm_shape = f"{arms or 'A'}, 3"
            want = f"(W={self.world_count}, {arm_shape})" if per_world else f"({arm_shape})"
            raise ValueError(f"{name} must have shape {want} with A = 1 or 2, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} holds NaN or infinite values")
        return arr

    def _world_rng(self, seed, w: int, *keys: int) -> np.random.Generator:
        """World ``w``'s generator: ``[seed, *keys, w]`` for one int seed, ``[seed[w], *keys]``
        for one seed per world."""
        if isinstance(seed, int | np.integer):
            return np.random.default_rng([int(seed), *keys, w])
        seeds = list(seed)
        if len(seeds) != self.world_count or not all(
            isinstance(s, int | np.integer) and s >= 0 for s in seeds
        ):
            raise ValueError(
                f"seed must be an int or {self.world_count} ints >= 0 (one per world), got {seed!r}"
            )
        return np.random.default_rng([int(seeds[w]), *keys])

    def _active(self, active) -> np.ndarray:
        if active is None:
            return np.ones(self.world_count, dtype=bool)
        mask = np.asarray(active)
        if mask.shape != (self.world_count,) or mask.dtype != np.bool_:
            raise ValueError(
                f"active must be a ({self.world_count},) bool array, got {mask.dtype} {mask.shape}"
            )
        return mask

    def _pick_validity(self, pick: np.ndarray, q: list[np.ndarray]):
        """(W,) bool: each world's pick points lie on its cloth, with the reasons."""
        reasons = [self._pick_refusal(w, pick[w], q[w]) for w in range(self.world_count)]
        return np.array([not r for r in reasons], dtype=bool), reasons

    def _pick_refusal(self, w: int, pick: np.ndarray, q: np.ndarray) -> str:
        """Why world ``w`` cannot grasp at ``pick`` ((A, 3), m), or ``""``: every point must lie
        within ``pick_tolerance`` of its cloth's surface (the nearest triangle, so any observed
        point does), and the world must not have diverged."""
        if self.diverged[w]:
            return self._diverged_reason[w]
        tol = self.config.gripper.pick_tolerance
        for a in range(pick.shape[0]):
            _, d, _ = _closest_on_mesh(q, self.garments[w].faces, pick[a])
            if d > tol:
                return (
                    f"arm {a} pick point is {d:.3f} m from the cloth's surface (bound {tol:.3f} m)"
                )
        return ""

    def _grasp_move_release(
        self,
        pick,
        waypoints,
        *,
        speed,
        settle,
        extra_settle_frames: int = 0,
        active=None,
        stop_on_cloth: bool = True,
    ) -> list[ActionResult]:
        """Grasp at ``pick`` in the valid, active worlds, drive the grippers along
        ``waypoints`` (a list of (W, A, 3) arrays, m), release, settle. ``stop_on_cloth``: as
        for :meth:`_load_paths`."""
        q = self.positions()
        valid, reasons = self._pick_validity(pick, q)
        acting = self._active(active) & valid
        self._grasp(pick, q, acting)
        speed = self.config.gripper.speed if speed is None else speed
        frames = self._drive(pick, waypoints, speed, acting, stop_on_cloth=stop_on_cloth)
        frames += self._release(settle=settle, extra_settle_frames=extra_settle_frames)
        return self._results(pick, waypoints[-1], valid, reasons, frames, active=acting)

    def _grasp(self, pick: np.ndarray, q: list[np.ndarray], acting: np.ndarray) -> np.ndarray:
        """Attaches each acting world's grasped particles to its arms' grippers; returns the
        (P,) gripper slot of every particle (-1: free)."""
        worlds = np.flatnonzero(acting)
        self._attach(worlds, [pick[w] for w in worlds], q)
        return self._slot_host.copy()

    def _attach(self, worlds, picks: list[np.ndarray], q: list[np.ndarray]) -> None:
        """Attaches the particles under each of ``worlds``' pick points ((A, 3) each, m) to
        that world's grippers, their offsets from the pick points kept."""
        S = self.config.scale
        flags = self.model.particle_flags.numpy().copy()
        for w, pick in zip(worlds, picks, strict=True):
            for a in range(pick.shape[0]):
                ids = self._starts[w] + self._grasped(w, q[w], pick[a])
                self._slot_host[ids] = w * _MAX_ARMS + a
                self._offset_host[ids] = (q[w][ids - self._starts[w]] - pick[a]) * S
                self._held[ids] = True
                flags[ids] &= ~_ACTIVE
        self.model.particle_flags.assign(flags)
        self._upload_grasps()

    def _release_worlds(self, worlds) -> None:
        """Opens the grippers of ``worlds``: their held particles move freely again."""
        flags = self.model.particle_flags.numpy().copy()
        for w in worlds:
            sl = slice(int(self._starts[w]), int(self._starts[w + 1]))
            held = self._slot_host[sl] >= 0
            flags[sl][held] |= _ACTIVE
            self._slot_host[sl] = -1
        self.model.particle_flags.assign(flags)
        self._upload_grasps()

    def _upload_grasps(self) -> None:
        self._grasp_slot.assign(self._slot_host)
        self._grasp_offset.assign(self._offset_host)

    def _load_paths(self, worlds, paths: list[np.ndarray], *, stop_on_cloth: bool) -> None:
        """Gives each of ``worlds`` its gripper path ((F + 1, A, 3) positions at frame
        boundaries, m, the world's frame) from its first frame on; the other worlds' grippers
        go on from where they are on their paths. ``stop_on_cloth``: the grippers stop
        lowering where the cloth they carry meets cloth under it (:meth:`_hold_above_cloth`)."""
        S = self.config.scale
        # where the others are: the device advances a path's frame once a driving frame, to
        # its last (so the host need not read it back)
        np.minimum(self._driven_host, self._last_frame_host, out=self._frame_host, casting="unsafe")
        for w, path in zip(worlds, paths, strict=True):
            self._driven_host[w] = 0
            self._stop_on_cloth[w] = stop_on_cloth
            frames = len(path) - 1
            if frames > _MAX_PATH_FRAMES:
                raise ValueError(
                    f"the gripper path takes {frames} frames, more than {_MAX_PATH_FRAMES}"
                )
            arms = slice(w * _MAX_ARMS, w * _MAX_ARMS + path.shape[1])
            self._path_host[: frames + 1, arms] = (path + self.world_offsets[w]) * S
            self._frame_host[w], self._last_frame_host[w] = 0, frames - 1
        self._path.assign(self._path_host.reshape(_MAX_PATH_FRAMES + 1, -1))
        self._frame.assign(self._frame_host)
        self._last_frame.assign(self._last_frame_host)

    def _drive(
        self, at: np.ndarray, waypoints, speed, acting: np.ndarray, *, stop_on_cloth: bool = True
    ) -> int:
        """Moves the grippers along straight segments between ``waypoints`` ((W, A, 3), m) at
        ``speed`` (m/s, one or one per segment), every world in lockstep; the grippers of
        worlds not ``acting`` stay at ``at``. ``stop_on_cloth``: as for :meth:`_load_paths`.
        Returns the frames simulated."""
        waypoints = [np.where(acting[:, None, None], p, at) for p in waypoints]
        path = _sample_path(waypoints, speed, self.config.frame_dt)  # (F + 1, W, A, 3)
        self._load_paths(
            range(self.world_count),
            [path[:, w] for w in range(self.world_count)],
            stop_on_cloth=stop_on_cloth,
        )
        frames = len(path) - 1
        for _ in range(frames):
            self._step_frame(driving=True)
        return frames

    def _release(self, *, settle: bool, extra_settle_frames: int = 0) -> int:
        """Opens every gripper; settles if asked. Returns the frames simulated."""
        self._release_worlds(range(self.world_count))
        if not settle:
            return 0
        return self.settle(max_frames=self.config.settle_frames + extra_settle_frames)

    def _results(self, pick, place, valid, reasons, frames: int, *, active) -> list[ActionResult]:
        results = []
        for w in range(self.world_count):
            if self.diverged[w]:
                results.append(ActionResult(False, self._diverged_reason[w], frames))
            elif not valid[w]:
                results.append(ActionResult(False, reasons[w], frames))
            elif not active[w]:
                results.append(ActionResult(False, "left alone (not active)", frames))
            else:
                results.append(
                    ActionResult(
                        True,
                        frames=frames,
                        pick=np.asarray(pick[w], dtype=np.float32),
                        place=np.asarray(place[w], dtype=np.float32),
                    )
                )
        return results

    def _grasp_radius(self, w: int) -> float:
        """The gripper's reach in world ``w``, m: ``grasp_radius``, or 1.1 edge lengths on a
        coarser mesh (so that a single particle never carries the garment)."""
        return max(self.config.gripper.grasp_radius, 1.1 * self.garments[w].edge_length)

    def _grasped(self, w: int, q: np.ndarray, point: np.ndarray) -> np.ndarray:
        """Particle ids a gripper at ``point`` ((3,), m, on the cloth's surface) attaches in
        world ``w``, by ``gripper.grasp`` (see :class:`~ugm.sim.config.GripperConfig`).

        Where none qualifies, the three vertices of the point's triangle. Adding that
        triangle's far vertices to a full ring pulled the neck of a hung top off the rod
        (tests/test_sim.py::test_hang_on_the_rack), so it is the fallback."""
        g, faces = self.config.gripper, self.garments[w].faces
        radius = self._grasp_radius(w)
        across = np.linalg.norm(q[:, :2] - point[:2], axis=1) <= radius
        tri = None
        if g.grasp == "topmost":
            ids = np.flatnonzero(across)
            ids = ids[q[ids, 2] >= q[ids, 2].max() - g.grasp_depth] if len(ids) else ids
        else:  # "sheet": the point's own sheet and the layers pinched with it
            tri, _, bary = _closest_on_mesh(q, faces, point)
            flat = self.garments[w].vertices[:, :2].astype(np.float64)
            at_flat = bary @ flat[faces[tri]]  # (2,) the point on the garment laid flat
            own_sheet = (np.linalg.norm(flat - at_flat, axis=1) <= radius) & (
                np.linalg.norm(q - point, axis=1) <= radius
            )
            pinched = across & (np.abs(q[:, 2] - point[2]) <= g.grasp_depth)
            ids = np.flatnonzero(own_sheet | pinched)
        if len(ids) == 0:
            tri = _closest_on_mesh(q, faces, point)[0] if tri is None else tri
            return faces[tri].astype(np.int64)
        return ids.astype(np.int64)

    def _step_frame(self, *, driving: bool = False) -> None:
        """One frame of substeps (grippers driven along their paths when ``driving``), then the
        per-world health check."""
        if self._use_graphs:
            if driving not in self._graphs:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._simulate_frame(driving)
                self._graphs[driving] = capture.graph
            wp.capture_launch(self._graphs[driving])
        else:
            self._simulate_frame(driving)
        self.frames_simulated += 1
        self._check_health()
        if driving:
            self._driven_host += 1
            self._hold_above_cloth()
        for callback in self.frame_callbacks:
            callback(self)

    def _hold_above_cloth(self) -> None:
        """Grippers whose next frame lowers the cloth they carry onto other cloth stop lowering
        there for the rest of their path: a held particle's motion is prescribed, so nothing
        else would keep it from pressing through the cloth it meets (a robot's gripper stops
        on contact). The carried layer stays a particle diameter (``2 x particle_radius``)
        above the cloth under it that does not move with the gripper (at a velocity more than
        half the gripper's own away from it): cloth hanging from the grasp moves with it and
        never stops it. The rest of the path keeps its horizontal motion at no lower height;
        the world's other arm stops with it, so that a two-arm grasp stays level."""
        k, S, dt = self._driven_host, self.config.scale, self.config.frame_dt
        moving = self._stop_on_cloth & (k <= self._last_frame_host)
        descending = {}  # world -> (arms it uses, their lowering this frame, m, gripper velocity)
        for w in np.flatnonzero(moving):
            slots = self._slot_host[self._starts[w] : self._starts[w + 1]]
            arms = np.unique(slots[slots >= 0]) - w * _MAX_ARMS
            if len(arms) == 0:
                continue
            cols = w * _MAX_ARMS + arms
            step = self._path_host[k[w] + 1, cols] - self._path_host[k[w], cols]  # (arms, 3)
            if np.any(step[:, 2] < -1e-9):
                last = self._path_host[k[w], cols] - self._path_host[max(k[w] - 1, 0), cols]
                velocity = (last if k[w] > 0 else step)[0] / S / dt  # m/s, as the cloth saw it
                descending[int(w)] = arms, -step[:, 2] / S, velocity
        if not descending:
            return
        q, qd, r = self.positions(), self.velocities(), self.config.cloth.particle_radius
        changed = False
        for w, (arms, lowering, velocity) in descending.items():
            held = self._slot_host[self._starts[w] : self._starts[w + 1]] >= 0
            apart = np.linalg.norm(qd[w] - velocity, axis=1)
            other = apart > 0.5 * max(float(np.linalg.norm(velocity)), 0.05)  # (V,) not carried
            room = _room_below(q[w], self.garments[w].faces, held, other) - 2 * r
            room = max(room, 0.0)  # m the carried cloth may still be lowered
            if np.all(lowering <= room):
                continue
            cols = w * _MAX_ARMS + arms
            floor = self._path_host[k[w], cols, 2] - room * S  # (arms,) sim units
            rows = self._path_host[k[w] + 1 :, cols, 2]
            self._path_host[k[w] + 1 :, cols, 2] = np.maximum(rows, floor)
            changed = True
        if changed:
            self._path.assign(self._path_host.reshape(_MAX_PATH_FRAMES + 1, -1))

    def _simulate_frame(self, driving: bool) -> None:
        cfg = self.config
        dt = cfg.frame_dt / cfg.substeps
        if cfg.cloth.self_contact and cfg.cloth.self_contact_rebuild_bvh:
            self.solver.rebuild_bvh(self._state_0)
        for k in range(cfg.substeps):
            self._state_0.clear_forces()
            if cfg.cloth.air_drag > 0:
                wp.launch(
                    _kernels.add_air_drag,
                    dim=self.model.tri_count,
                    inputs=[
                        self.model.tri_indices,
                        self._state_0.particle_q,
                        self._state_0.particle_qd,
                        cfg.cloth.density,
                        cfg.cloth.air_drag / cfg.scale,
                        self._state_0.particle_f,
                    ],
                    device=self.device,
                )
            self.solver.step(self._state_0, self._state_1, self._control, None, dt)
            if driving:
                wp.launch(
                    _kernels.drive_grasped,
                    dim=self.model.particle_count,
                    inputs=[
                        self._grasp_slot,
                        self._grasp_offset,
                        self._path,
                        self._frame,
                        _MAX_ARMS,
                        (k + 1) / cfg.substeps,
                        cfg.frame_dt,
                        self._state_1.particle_q,
                        self._state_1.particle_qd,
                    ],
                    device=self.device,
                )
            self._state_0, self._state_1 = self._state_1, self._state_0
        if driving:
            wp.launch(
                _kernels.advance_frame,
                dim=self.world_count,
                inputs=[self._frame, self._last_frame],
                device=self.device,
            )

    def _check_health(self) -> None:
        """Keeps each world's largest particle speed (m/s) in ``self._speeds`` and flags worlds
        whose state went NaN or whose particles exceed ``explode_speed``; a flagged world goes
        back to its flat state and its particles stop, so the others go on."""
        q = self._state_0.particle_q.numpy()
        qd = self._state_0.particle_qd.numpy()
        speed = np.linalg.norm(qd, axis=1) / self.config.scale
        for w in range(self.world_count):
            sl = slice(self._starts[w], self._starts[w + 1])
            self._speeds[w] = 0.0 if self.diverged[w] else speed[sl].max()
            if self.diverged[w]:
                continue
            bad_value = not (np.all(np.isfinite(q[sl])) and np.all(np.isfinite(qd[sl])))
            too_fast = not bad_value and self._speeds[w] > self.config.explode_speed
            if bad_value or too_fast:
                what = "NaN state" if bad_value else f"speed {self._speeds[w]:.1f} m/s"
                self._freeze(w, f"world {w} diverged ({what}) at frame {self.frames_simulated}")
                self._speeds[w] = 0.0

    def _freeze(self, w: int, reason: str) -> None:
        sl = slice(int(self._starts[w]), int(self._starts[w + 1]))
        for state in (self._state_0, self._state_1):
            q = state.particle_q.numpy().copy()
            qd = state.particle_qd.numpy().copy()
            q[sl], qd[sl] = self._scene_rest[sl], 0.0
            state.particle_q.assign(q)
            state.particle_qd.assign(qd)
        flags = self.model.particle_flags.numpy().copy()
        flags[sl] &= ~_ACTIVE
        self.model.particle_flags.assign(flags)
        self._slot_host[sl] = -1
        self._upload_grasps()
        self.diverged[w] = True
        self._diverged_reason[w] = reason


def _drop_pick(q: np.ndarray, rng) -> np.ndarray:
    """A drop's grasp ((1, 3), m): a random particle of the upper half of ``q`` ((V, 3), m)."""
    top = np.flatnonzero(q[:, 2] >= np.percentile(q[:, 2], 50))
    return q[rng.choice(top)][None].astype(np.float64)


def _drop_waypoints(pick: np.ndarray, height: float) -> list[np.ndarray]:
    """A drop's gripper path corners ((n, A, 3) each, m): straight up from ``pick`` to
    ``height`` (m above the table), then a hold."""
    up = _with_z(pick, np.full(pick.shape[:-1] + (1,), height))
    return [pick, up, up]


ROD_EDGE_RATIO = 0.7
"""The rod's radius plus the particle radius must reach this times a garment's edge length.

The cloth meets colliders only with its particles (sphere-swept mesh vertices), so a rod whose
radius plus the particle radius is below a triangle's circumradius (0.58 x the edge of an
equilateral one) slips through the triangle's middle; a hanging garment's edges stretch by
about 20%. Measured on tiny tops (4.7 cm edges, 2-core CPU, 2026-12-17): hung flat by the back
neck point, 1 of 4 stayed on a 2 cm rod (they slid through it) and 4 of 4 on a 3.5 cm one."""


def _check_rod(rod_radius: float, particle_radius: float, garments) -> None:
    """ValueError when the rack's rod is too thin for a garment's mesh (``ROD_EDGE_RATIO``)."""
    edge = max(float(g.edge_length) for g in garments)
    need = ROD_EDGE_RATIO * edge - particle_radius
    if rod_radius < need:
        raise ValueError(
            f"rack rod_radius={rod_radius:g} m is too thin for garments with {edge:.3f} m edges: "
            f"the cloth slips through it between its particles (radius {particle_radius:g} m). "
            f"Use rod_radius >= {need:.3f} m (for ugm-evaluate: "
            f"task.rack.rod_radius={math.ceil(need * 1000) / 1000:g})"
        )


def _with_z(points: np.ndarray, z: np.ndarray) -> np.ndarray:
    out = np.array(points, dtype=np.float64, copy=True)
    out[..., 2] = np.broadcast_to(z, out.shape[:-1] + (1,))[..., 0]
    return out


def _sample_path(waypoints: list[np.ndarray], speed, frame_dt: float) -> np.ndarray:
    """(F + 1, W, A, 3) gripper positions at frame boundaries along straight segments between
    (W, A, 3) waypoints; all worlds and arms move in lockstep, each segment taking as many frames
    as its longest move needs at ``speed`` (m/s, one value or one per segment). A segment that
    moves nothing (a hold) takes 5 frames."""
    speeds = speed if isinstance(speed, list | tuple) else [speed] * (len(waypoints) - 1)
    out = [np.asarray(waypoints[0], dtype=np.float64)[None]]
    for a, b, v in zip(waypoints[:-1], waypoints[1:], speeds, strict=True):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        longest = float(np.linalg.norm(b - a, axis=-1).max())
        n = max(5, math.ceil(longest / (v * frame_dt)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None, None, None]
        out.append(a[None] + t * (b - a)[None])
    return np.concatenate(out)


def _room_below(q: np.ndarray, faces: np.ndarray, held: np.ndarray, resting: np.ndarray) -> float:
    """How far, m, the held particles of one world can be lowered before they touch the
    ``resting`` cloth under them (the cloth that does not move with them): the least
    vertical distance from a held particle down to a triangle of resting particles, or from
    a held triangle down to a resting particle. ``q``: (V, 3) positions, m; ``held``,
    ``resting``: (V,) bool. ``inf`` where nothing rests under them."""
    resting = resting & ~held
    held_ids, resting_ids = np.flatnonzero(held), np.flatnonzero(resting)
    room = np.inf
    on = faces[resting[faces].all(axis=1)]
    if len(held_ids) and len(on):  # a held particle over resting cloth
        depth = q[held_ids, 2][:, None] - _under(q[held_ids, :2], q[on])
        room = min(room, float(depth[np.isfinite(depth) & (depth > 0)].min(initial=np.inf)))
    held_tris = faces[held[faces].all(axis=1)]
    if len(held_tris) and len(resting_ids):  # resting cloth under a held triangle
        depth = _under(q[resting_ids, :2], q[held_tris]) - q[resting_ids, 2][:, None]
        room = min(room, float(depth[np.isfinite(depth) & (depth > 0)].min(initial=np.inf)))
    return room


def _under(xy: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(n, T) height of each (T, 3, 3) triangle where each of the (n, 2) points ``xy`` lies
    over or under it in the vertical; nan where the point is outside its outline."""
    a, ab, ac = tri[:, 0, :2], tri[:, 1, :2] - tri[:, 0, :2], tri[:, 2, :2] - tri[:, 0, :2]
    area = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]  # (T,) twice the signed area
    d = xy[:, None, :] - a[None]  # (n, T, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (d[..., 0] * ac[:, 1] - d[..., 1] * ac[:, 0]) / area
        v = (ab[:, 0] * d[..., 1] - ab[:, 1] * d[..., 0]) / area
    inside = (u >= 0) & (v >= 0) & (u + v <= 1) & (np.abs(area) > 1e-12)
    z = tri[None, :, 0, 2] + u * (tri[None, :, 1, 2] - tri[None, :, 0, 2])
    z = z + v * (tri[None, :, 2, 2] - tri[None, :, 0, 2])
    return np.where(inside, z, np.nan)


def _distance_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distance of each of the (N, D) points to the segment from ``a`` to ``b``."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _closest_on_mesh(q: np.ndarray, faces: np.ndarray, point: np.ndarray):
    """The triangle of the mesh ``(q, faces)`` nearest to ``point`` ((3,), m): its index, the
    distance to it (m) and the (3,) barycentric weights of the closest point on it (Ericson's
    closest-point-on-triangle regions, for every triangle at once)."""
    tri = np.asarray(q, dtype=np.float64)[faces]  # (F, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    p = np.asarray(point, dtype=np.float64)
    ab, ac = b - a, c - a
    d1, d2 = (ab * (p - a)).sum(1), (ac * (p - a)).sum(1)
    d3, d4 = (ab * (p - b)).sum(1), (ac * (p - b)).sum(1)
    d5, d6 = (ab * (p - c)).sum(1), (ac * (p - c)).sum(1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2

    def on_edge(i: int, j: int, t: np.ndarray) -> np.ndarray:
        out = np.zeros((len(t), 3))
        out[:, i], out[:, j] = 1.0 - t, t
        return out

    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        bary = np.stack([va, vb, vc], 1) / np.where(np.abs(denom) > 0, denom, 1.0)[:, None]
        # Ericson's regions, the first that holds wins: so apply them last to first
        regions = [
            ((d1 <= 0) & (d2 <= 0), np.eye(3)[np.zeros(len(a), int)]),
            ((d3 >= 0) & (d4 <= d3), np.eye(3)[np.ones(len(a), int)]),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), on_edge(0, 1, d1 / (d1 - d3))),
            ((d6 >= 0) & (d5 <= d6), np.eye(3)[np.full(len(a), 2)]),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), on_edge(0, 2, d2 / (d2 - d6))),
            (
                (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
                on_edge(1, 2, (d4 - d3) / ((d4 - d3) + (d5 - d6))),
            ),
        ]
        for mask, weights in reversed(regions):
            bary = np.where(mask[:, None], weights, bary)
    bary = np.nan_to_num(bary)
    dist = np.linalg.norm(np.einsum("fk,fkd->fd", bary, tri) - p, axis=1)
    best = int(np.argmin(dist))
    return best, float(dist[best]), bary[best]

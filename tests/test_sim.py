"""The simulator on the CPU: tiny garments, short horizons, the ``sim=cpu`` settings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from omegaconf import OmegaConf

from ugm import conf
from ugm.garments import make_garment
from ugm.sim import GarmentSim, RackConfig, SimConfig, metrics
from ugm.sim.bench import sim_config


def cpu_config(**changes) -> SimConfig:
    """ugm's ``conf/sim/cpu.yaml``, with a small camera image."""
    cfg = conf.compose("train", ["sim=cpu"])
    values = OmegaConf.to_container(cfg.sim, resolve=True)
    values["camera"]["resolution"] = 96
    for key, value in changes.items():
        if isinstance(value, dict):
            values[key] = {**(values.get(key) or {}), **value}
        else:
            values[key] = value
    return SimConfig.from_dict(values)


@pytest.fixture(scope="module")
def top():
    return make_garment("tops", seed=1, resolution="tiny", sleeve_length=0.4)


@pytest.fixture(scope="module")
def sim(top):
    return GarmentSim([top], config=cpu_config())


@pytest.fixture(scope="module")
def two_worlds(top):
    return GarmentSim(
        [top, make_garment("trousers", seed=2, resolution="tiny")], config=cpu_config()
    )


def point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(P, T) distance from each point (P, 3) to each triangle (T, 3, 3), metres; sampled on a
    fine barycentric lattice (error under 1 mm for these triangles)."""
    n = 24
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], 1) / n
    samples = np.einsum("lk,tkd->tld", bary, tri)  # (T, L, 3)
    d = np.linalg.norm(p[:, None, None] - samples[None], axis=-1)  # (P, T, L)
    return d.min(axis=-1)


def test_flat_garment_stays_flat(two_worlds, top):
    sim = two_worlds
    sim.reset()
    sim.settle(max_frames=10)
    q = sim.positions()
    assert len(q) == 2 and q[0].shape == top.vertices.shape and q[0].dtype == np.float32
    for w, g in enumerate(sim.garments):
        assert np.all(np.isfinite(q[w]))
        assert metrics.coverage(q[w], g) > 0.97
        assert q[w][:, 2].min() > -0.001 and q[w][:, 2].max() < 0.03
    assert not sim.diverged.any()


def test_drop_crumples_above_the_table(sim):
    sim.reset()
    results = sim.drop(height=1.0, seed=3)
    assert all(r.valid for r in results), results
    for w, g in enumerate(sim.garments):
        q = sim.positions()[w]
        assert np.all(np.isfinite(q))
        assert q[:, 2].min() > -sim.config.cloth.particle_radius, "a particle sank into the table"
        assert q[:, 2].max() < 0.3, "the garment should be lying down after settling"
        assert metrics.coverage(q, g) < 0.85, "a dropped garment should be crumpled"
        order = metrics.layer_order(g, q, exclude=sim.held_particles()[w])
        assert order.pairs > 0 and order.crossed == 0, f"layers passed through: {order}"


def test_detection_when_moved_skips_cloth_at_rest_and_keeps_a_drop_apart(top):
    """``self_contact_detection=moved``: a flat garment at rest is detected once a substep
    (before it; its inertial step is far below the budget's share), a dropped one before
    iterations too (the fall, 2026-12-22: 1.87 a substep against ``twice``'s 2), and the drop
    ends with its layers in order, above the table."""
    sim = GarmentSim([top], config=cpu_config(cloth={"self_contact_detection": "moved"}))
    substeps = sim.config.substeps

    def detections() -> int:
        return int(sim.solver.detections.numpy()[0])

    start = detections()
    sim.step(2)
    assert detections() - start == 2 * substeps
    start = detections()
    results = sim.drop(height=1.0, seed=3)
    assert results[0].valid, results
    assert detections() - start > results[0].frames * substeps
    q = sim.positions()[0]
    assert q[:, 2].min() > -sim.config.cloth.particle_radius, "a particle sank into the table"
    order = metrics.layer_order(top, q, exclude=sim.held_particles()[0])
    assert order.pairs > 0 and order.crossed == 0, f"layers passed through: {order}"
    assert not sim.diverged.any()


def test_a_frame_replayed_from_its_graph_is_the_frame_stepped_launch_by_launch(top):
    """On the CPU too every frame is one recorded graph (Warp's launches replayed in C++,
    without Python's cost of each launch): the same trajectory, bit for bit, as stepping
    launch by launch, for the default detection and for ``moved`` (whose detections are
    conditional branches of the graph), through a gripper's driven frames and free ones."""
    corner = top.vertices[np.argmax(top.vertices[:, 0] + top.vertices[:, 1])]
    pick, place = corner[None, None], (corner + [-0.12, -0.08, 0.0])[None, None]
    for detection in ("twice", "moved"):
        runs = []
        for graphs in (False, True):
            config = cpu_config(cloth={"self_contact_detection": detection})
            assert GarmentSim([top], config=config)._use_graphs  # the CPU's default
            sim = GarmentSim([top], config=config, graphs=graphs)
            result = sim.pick_place(pick, place, lift_height=0.05, settle=False)[0]
            assert result.valid, result
            sim.step(3)
            runs.append((sim.positions()[0], int(sim.solver.detections.numpy()[0])))
        (stepped, stepped_detections), (replayed, replayed_detections) = runs
        assert np.array_equal(stepped, replayed), detection
        assert stepped_detections == replayed_detections, detection
    with pytest.raises(ValueError, match="graphs=True needs an even substep count"):
        GarmentSim([top], config=cpu_config(substeps=5), graphs=True)


def test_layer_order_check_sees_layers_pass_without_self_contact(top):
    """The check of the drop above can fail: without self-contact a drop lets the layers pass
    through each other (16 of the 28 pairs checked crossed after this one, 2026-12-16)."""
    sim = GarmentSim([top], config=cpu_config(cloth={"self_contact": False}))
    sim.drop(height=0.3, seed=3)
    order = metrics.layer_order(top, sim.positions()[0], exclude=sim.held_particles()[0])
    assert order.crossed > 0, order
    assert metrics.self_intersections(top, sim.positions()[0]) > 0


def test_fold_sleeve_onto_body_keeps_layers_apart(sim, top):
    sim.reset()
    q = sim.positions()
    kp = top.keypoints
    pick = q[0][[kp["left_sleeve_end"]]][None]
    place = q[0][[kp["neck_front_center"]]][None].copy()
    place[..., 2] = 0.01
    results = sim.pick_place(pick, place)
    assert results[0].valid, results
    np.testing.assert_allclose(results[0].pick, pick[0], atol=1e-6)  # the action is reported
    assert results[0].place.shape == (1, 3)
    q = sim.positions()[0]
    assert np.linalg.norm(q[kp["left_sleeve_end"], :2] - place[0, 0, :2]) < 0.1
    sleeve = np.flatnonzero(top.parts == top.part_names.index("left_sleeve"))
    torso = top.faces[np.all(top.parts[top.faces] == 0, axis=1)]
    torso_ids = np.flatnonzero(top.parts == 0)
    flat = top.vertices
    from_root = np.min(np.linalg.norm(flat[sleeve, None] - flat[None, torso_ids], axis=-1), 1)
    far = sleeve[from_root > 2.5 * top.edge_length]  # not sewn next to the torso
    over = far[q[far, 0] < 0.2]  # and now lying over the body
    assert len(over) > 5
    gap = point_triangle_distance(q[over], q[torso]).min()
    margin = sim.config.cloth.self_contact_margin
    # VBD's contact is a penalty with a log barrier inside half the margin: the closest of the
    # ~40 sleeve vertices over the body comes 0.4-2 mm near it, from frame to frame, under the
    # sleeve's weight and bending, but never through (a crossing would bring it to ~0)
    assert gap > 0.05 * margin, f"layers {gap * 1000:.2f} mm apart, contact margin {margin} m"
    order = metrics.layer_order(top, q, exclude=sim.held_particles()[0])
    assert order.crossed == 0, f"front and back layers passed through: {order}"
    assert metrics.coverage(q, top) < 0.95


def test_observation_traces_vertices(sim):
    sim.reset()
    first = sim.observe(500, seed=0)
    q0 = sim.positions()
    sim.drop(height=0.6, seed=1)
    second = sim.observe(500, seed=0)
    q1 = sim.positions()
    for w, g in enumerate(sim.garments):  # one world here
        for obs, q in ((first[w], q0[w]), (second[w], q1[w])):
            assert obs.points.shape == (500, 3) and obs.vertex_ids.shape == (500,)
            assert obs.visible.shape == (len(g.vertices),) and obs.mask.shape == (96, 96)
            near = np.linalg.norm(obs.points - q[obs.vertex_ids], axis=1)
            assert np.percentile(near, 95) < 1.2 * g.edge_length
        both = np.intersect1d(first[w].vertex_ids, second[w].vertex_ids)
        assert len(both) > 10  # the same vertex seen in both states carries the same id
        assert set(first[w].vertex_ids) != set(second[w].vertex_ids)


def test_invalid_pick_is_reported_per_world(two_worlds):
    sim = two_worlds
    sim.reset()
    q = sim.positions()
    pick = np.stack([q[0][[5]], q[1][[5]] + [0.0, 0.0, 0.5]])  # world 1: 0.5 m above its cloth
    place = pick + [0.1, 0.0, 0.0]
    results = sim.pick_place(pick, place, settle=False)
    assert results[0].valid
    assert not results[1].valid and "from the cloth's surface" in results[1].reason
    assert np.allclose(sim.positions()[1], q[1], atol=0.01)  # world 1 was not touched
    with pytest.raises(ValueError, match=r"pick must have shape \(W=2, A, 3\)"):
        sim.pick_place(np.zeros((3, 1, 3)), np.zeros((3, 1, 3)))
    with pytest.raises(ValueError, match="NaN"):
        sim.pick_place(np.full((2, 1, 3), np.nan), np.zeros((2, 1, 3)))


def test_play_of_one_world_is_the_primitive(sim, top):
    """One world's move through ``play`` is bit for bit the all-worlds primitive."""
    sim.reset()  # the module's sim: whatever the previous test left
    q = sim.positions()[0]
    pick = q[[top.keypoints["left_shoulder"]]]
    place = pick + [0.1, 0.05, 0.0]
    sim.pick_place(pick[None], place[None], lift_height=0.05, settle=False)
    sim.settle(max_frames=3)
    primitive = sim.positions()[0]
    sim.reset()
    move = sim.pick_place_move(0, pick, place, lift_height=0.05)
    move = dataclasses.replace(move, settle_frames=3)
    moves, results = [move], []
    frames = sim.play(lambda w: moves.pop() if moves else None, lambda w, r: results.append(r))
    assert len(results) == 1 and results[0].valid and frames == results[0].frames
    np.testing.assert_array_equal(sim.positions()[0], primitive)
    with pytest.raises(ValueError, match=r"pick must have shape \(A, 3\)"):
        sim.pick_place_move(0, np.zeros((1, 1, 3)), place)


def test_play_runs_each_world_at_its_own_pace(two_worlds):
    """With recycling a world starts its next move the frame its last one settled, while the
    other world still moves (and that world's gripper goes on along its path: the carried
    point lands where it was placed); in lockstep each round waits for the slower world."""
    sim = two_worlds

    def schedule(lockstep: bool):
        sim.reset()
        lengths = {0: [0.05, 0.6], 1: [0.6, 0.05]}  # m of carry: a short and a long move each
        settled = []  # (world, frame it settled, its result)
        carried = {}  # world -> (the carried particle, where it was placed)

        def next_move(w):
            if not lengths[w]:
                return None
            q = sim.positions()[w]
            particle = int(np.argmax(q[:, 0]))  # the rightmost point, carried to the right
            pick = q[[particle]]
            place = pick + [lengths[w].pop(0), 0, 0]
            carried[w] = particle, place[0, :2]
            move = sim.pick_place_move(w, pick, place, lift_height=0.03)
            return dataclasses.replace(move, settle_frames=2)

        def on_settled(w, result):
            particle, place = carried[w]
            landed = np.linalg.norm(sim.positions()[w][particle, :2] - place)
            assert landed < 0.1, f"world {w}'s carried point landed {landed:.3f} m from its place"
            settled.append((w, sim.frames_simulated - start, result))

        start = sim.frames_simulated
        frames = sim.play(next_move, on_settled, lockstep=lockstep)
        assert all(r.valid and r.measured["settle_frames"] <= 2 for *_, r in settled), settled
        return frames, settled

    frames, settled = schedule(lockstep=False)
    for w in (0, 1):  # each world's moves follow each other without a gap
        ends = [at for v, at, _ in settled if v == w]
        assert ends == np.cumsum([r.frames for v, _, r in settled if v == w]).tolist()
    assert frames == max(at for _, at, _ in settled)
    lockstep_frames, rounds = schedule(lockstep=True)
    assert [w for w, *_ in rounds] == [0, 1, 1, 0]  # the short move settles first each round
    first_round = max(at for _, at, _ in rounds[:2])
    assert rounds[2][1] == first_round + rounds[2][2].frames  # waited for the slower world
    assert lockstep_frames > frames


def test_a_lowered_grasp_stops_on_the_cloth_under_it(sim, top):
    """A top lifted by its middle and lowered to the table lands before the gripper gets
    there; the held cloth stops on it instead of being pressed through it (before the stop:
    150 edges through triangles after this move; with it, none)."""
    sim.reset()
    q = sim.positions()[0]
    top_layer = q[:, 2] >= q[:, 2].max() - 0.01
    middle = np.linalg.norm(q[:, :2] - q[:, :2].mean(axis=0), axis=1)
    pick = q[[int(np.argmin(np.where(top_layer, middle, np.inf)))]][None]
    place = pick + [0.1, 0.0, 0.0]
    place[..., 2] = 0.0
    [result] = sim.pick_place(pick, place, lift_height=0.4)
    assert result.valid, result
    q = sim.positions()[0]
    assert metrics.self_intersections(top, q) == 0
    assert q[:, 2].max() < 0.3  # let go of, on the heap


def test_a_point_on_a_triangle_is_grasped_with_that_triangle(top):
    """A point on the cloth between vertices (as a camera sees it) is accepted however far its
    nearest vertex is, and the gripper holds the triangle it lies on."""
    sim = GarmentSim(
        [top], config=cpu_config(gripper={"pick_tolerance": 0.005, "grasp_radius": 0.001})
    )
    q = sim.positions()[0]
    tri = q[top.faces]  # (F, 3, 3)
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    top_layer = tri[:, :, 2].min(axis=1) > q[:, 2].min() + 0.004
    face = int(np.argmax(np.where(top_layer, area, 0.0)))
    centroid = tri[face].mean(axis=0)
    assert np.linalg.norm(q - centroid, axis=1).min() > 0.005  # no vertex within the bound
    pick = centroid[None, None]
    results = sim.pick_place(pick, pick + [0.0, 0.0, 0.15], lift_height=0.0, settle=False)
    assert results[0].valid, results[0].reason
    lifted = sim.positions()[0][top.faces[face]]
    assert np.all(lifted[:, 2] > q[top.faces[face], 2] + 0.1), lifted
    far = sim.pick_place(pick + [0.0, 0.0, 0.3], pick, settle=False)[0]
    assert not far.valid and "from the cloth's surface (bound 0.005 m)" in far.reason


def test_a_point_beside_a_heap_is_grasped_with_its_own_sheet(sim, top):
    """With ``gripper.grasp=sheet`` the gripper holds the sheet its pick point lies on and the
    layers pinched with it, not the top of a fold that rises beside the point, which is what
    the default ``topmost`` holds (one particle of the fold, far away on the garment, the
    picked corner left on the table)."""
    pinch = GarmentSim([top], config=cpu_config(gripper={"grasp": "sheet"}))
    q = pinch.positions()[0].astype(np.float64)
    corner = top.keypoints["left_hem_corner"]
    flat = top.vertices[:, :2]
    radius = pinch._grasp_radius(0)
    far = np.flatnonzero(np.linalg.norm(flat - flat[corner], axis=1) > 0.3)
    fold = far[:3]  # cloth from elsewhere on the garment, folded over to beside the corner
    beside = np.array([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.4, 0.4, 0.0]]) * radius
    q[fold] = q[corner] + beside + [0.0, 0.0, 0.05]  # 5 cm up, within the radius across
    held = pinch._grasped(0, q, q[corner])
    assert corner in held
    assert not set(fold) & set(held.tolist())
    assert np.all(np.linalg.norm(flat[held] - flat[corner], axis=1) <= radius + 1e-9)
    assert set(sim._grasped(0, q, q[corner]).tolist()) <= set(fold)  # topmost: the fold only
    # a flap laid on the cloth is pinched with the layer under it, as topmost takes it
    stacked = pinch.positions()[0].astype(np.float64)
    stacked[corner, 2] += 0.006
    ring = np.flatnonzero(np.linalg.norm(stacked[:, :2] - stacked[corner, :2], axis=1) <= radius)
    assert set(ring) <= set(pinch._grasped(0, stacked, stacked[corner]).tolist())
    assert set(ring) <= set(sim._grasped(0, stacked, stacked[corner]).tolist())


def test_diverging_world_is_flagged_and_others_go_on(two_worlds):
    sim = two_worlds
    sim.reset()
    qd = sim._state_0.particle_qd.numpy().copy()
    start, end = sim._starts[1], sim._starts[2]
    qd[start:end] = np.nan  # world 1 blows up
    sim._state_0.particle_qd.assign(qd)
    sim.settle(max_frames=3)
    assert sim.diverged.tolist() == [False, True]
    q = sim.positions()
    assert np.all(np.isfinite(q[1]))
    results = sim.drop(height=0.2, seed=0, settle=False)
    assert results[0].valid
    assert not results[1].valid and "world 1 diverged" in results[1].reason
    sim.reset()
    assert not sim.diverged.any()


SMALL_RACK = {"rod_height": 0.8, "rod_y": 0.3, "rod_radius": 0.035}
"""A rack for one tiny top: low enough for short hangs, a rod thick enough for its edges."""


def test_hang_on_the_rack():
    g = make_garment("tops", seed=4, resolution="tiny", sleeve_length=0.3)
    sim = GarmentSim([g], config=cpu_config(rack=SMALL_RACK))
    q = sim.positions()[0]
    pick = q[[g.keypoints["neck_back_center"]]][None]
    results = sim.hang(pick)
    assert results[0].valid, results
    rack = sim.config.rack
    check = metrics.hang_check(
        sim.positions()[0],
        rod_start=(-rack.rod_length / 2, rack.rod_y, rack.rod_height),
        rod_end=(rack.rod_length / 2, rack.rod_y, rack.rod_height),
        rod_radius=rack.rod_radius,
    )
    assert check.success, check.reason
    with pytest.raises(ValueError, match="rack"):
        GarmentSim([g], config=cpu_config()).hang(pick)
    # the default 2 cm rod suits default garments; tiny ones slip through it
    with pytest.raises(
        ValueError, match=r"rod_radius=0.02 m is too thin for garments with 0.0\d\d m"
    ):
        GarmentSim([g], config=cpu_config(rack={}))


def test_rack_friction_sets_the_rack_surface_alone():
    """``rack.friction`` is the cloth-rack coefficient (Newton takes the geometric mean of the
    cloth's and the shape's, so the shapes get friction^2 / cloth friction); None keeps the
    table's."""
    g = make_garment("tops", seed=4, resolution="tiny")
    cloth = cpu_config().cloth.friction
    mu = {}
    for friction in (None, 1.0):
        sim = GarmentSim([g], config=cpu_config(rack={**SMALL_RACK, "friction": friction}))
        mu[friction] = sim.model.shape_material_mu.numpy()  # the post, the rod, the table
    assert np.allclose(mu[None], cloth)
    assert np.allclose(mu[1.0][:2], 1.0**2 / cloth) and mu[1.0][2] == pytest.approx(cloth)
    with pytest.raises(ValueError, match=r"rack.friction=-1.0 must be >= 0"):
        cpu_config(rack={**SMALL_RACK, "friction": -1.0})


def test_hang_carries_the_garment_over_the_rods_middle():
    """A top lying behind the rod and past its end (the rod is 0.6 m long, the neck 0.5 m from
    its middle): carried straight over, it would miss the rod; the hang lifts it on its own side,
    carries it to the middle and across (here towards -y). Checked at the release, before the
    garment settles: whether it then stays is the drape's balance, not the carry's."""
    g = make_garment("tops", seed=4, resolution="tiny", sleeve_length=0.3)
    rack = {**SMALL_RACK, "rod_length": 0.6}
    sim = GarmentSim([g], config=cpu_config(rack=rack))
    sim.set_positions([g.vertices + np.array([0.5, 0.8, 0.0], dtype=np.float32)])
    q = sim.positions()[0]
    neck = q[g.keypoints["neck_back_center"]]
    assert neck[0] > 0.3 + 0.15 and neck[1] > 0.3 + 0.2  # beyond the rod's end, behind it
    results = sim.hang(neck[None, None], settle=False)
    assert results[0].valid, results
    q = sim.positions()[0]
    check = metrics.hang_check(
        q, rod_start=(-0.3, 0.3, 0.8), rod_end=(0.3, 0.3, 0.8), rod_radius=0.035
    )
    assert check.success, check.reason
    assert abs(q[:, 0].mean()) < 0.15  # over the rod's middle
    below = q[:, 2] < 0.8
    assert (q[below, 1] < 0.3).sum() > 20 and (q[below, 1] > 0.3).sum() > 20  # on both sides


def test_config_errors():
    with pytest.raises(ValueError, match=r"unknown sim.cloth setting\(s\) \['stiffness'\]"):
        SimConfig.from_dict({"cloth": {"stiffness": 1.0}})
    with pytest.raises(ValueError, match="fps"):
        SimConfig(fps=0)
    with pytest.raises(ValueError, match=r"self_contact_detection='sometimes'.*'twice'"):
        SimConfig.from_dict({"cloth": {"self_contact_detection": "sometimes"}})
    for share in (0, 1):
        with pytest.raises(ValueError, match=rf"self_contact_redetect={share} must be in \(0, 1\)"):
            SimConfig.from_dict({"cloth": {"self_contact_redetect": share}})
    with pytest.raises(ValueError, match=r"self_contact_truncation='never'.*'iteration'"):
        SimConfig.from_dict({"cloth": {"self_contact_truncation": "never"}})
    with pytest.raises(ValueError, match="self_contact_edge_buffer=0 must be an int >= 1"):
        SimConfig.from_dict({"cloth": {"self_contact_edge_buffer": 0}})
    with pytest.raises(ValueError, match=r"self_friction=0.0 > 0 or null"):
        SimConfig.from_dict({"cloth": {"friction": 0.5, "self_friction": 0.0}})
    with pytest.raises(ValueError, match=r"friction_epsilon=0 must be > 0"):
        SimConfig.from_dict({"cloth": {"friction_epsilon": 0}})
    with pytest.raises(ValueError, match=r"gripper.fling_lift_tries=1.5 must be an int >= 0"):
        SimConfig.from_dict({"gripper": {"fling_lift_tries": 1.5}})
    with pytest.raises(ValueError, match=r"gripper.grasp='widest': valid are 'topmost', 'sheet'"):
        SimConfig.from_dict({"gripper": {"grasp": "widest"}})
    with pytest.raises(ValueError, match=r"gripper.fling_reach='far': valid are 'flat', 'hang"):
        SimConfig.from_dict({"gripper": {"fling_reach": "far"}})
    with pytest.raises(ValueError, match="at least one garment"):
        GarmentSim([])
    assert SimConfig.from_dict({"rack": {}}).rack == RackConfig()


def test_contact_filter_is_newtons_ring_filter(two_worlds):
    """The sparse-product filter the simulator gives its detector is exactly the list Newton's
    own loops build (ring threshold 2), across two worlds of different garments."""
    from newton._src.geometry import tri_mesh_collision as tmc

    model = two_worlds.model
    adjacency = model.soft_mesh_adjacency.init_vertex_adjacency(model.particle_count)
    v_edges, v_edge_offsets, v_tris, v_tri_offsets = (
        tmc._as_numpy(a)
        for a in (
            adjacency.v_adj_edges,
            adjacency.v_adj_edges_offsets,
            adjacency.v_adj_tris,
            adjacency.v_adj_tris_offsets,
        )
    )
    edges = model.edge_indices.numpy()
    newtons = (
        *tmc.set_to_csr(
            tmc.build_vertex_n_ring_tris_collision_filter(
                2, model.particle_count, edges, v_edges, v_edge_offsets, v_tris, v_tri_offsets
            )
        ),
        *tmc.set_to_csr(
            tmc.build_edge_n_ring_edge_collision_filter(2, edges, v_edges, v_edge_offsets)
        ),
    )
    detector = two_worlds.solver.collision_pipeline._ensure_soft_self_contact_detector()
    ours = (
        detector.vertex_triangle_filtering_list,
        detector.vertex_triangle_filtering_list_offsets,
        detector.edge_filtering_list,
        detector.edge_filtering_list_offsets,
    )
    for got, want in zip(ours, newtons, strict=True):
        np.testing.assert_array_equal(got.numpy(), want)


def _model_contents(model) -> dict:
    """Every array (as numpy), array list and plain value of a finalized Newton model."""
    import warp as wp

    contents = {}
    for name, value in vars(model).items():
        if isinstance(value, wp.array):
            contents[name] = value.numpy()
        elif isinstance(value, list) and all(isinstance(v, wp.array) for v in value):
            contents[name] = [v.numpy() for v in value]
        elif isinstance(value, (bool, int, float, str, tuple)) or value is None:
            contents[name] = value
    return contents


def test_fast_build_is_newtons_build(monkeypatch):
    """The worlds built with ``ClothBuilder`` (numpy bending edges and colouring graph, numpy
    vertices) finalize to the model Newton's own ``add_cloth_mesh`` and ``color`` give: every
    array equal element for element (colours, edges and their order, rest angles, masses)."""
    from ugm.sim import sim as sim_module

    garments = [
        make_garment("tops", seed=3, resolution="tiny"),
        make_garment("tops", seed=4, resolution="tiny"),
        make_garment("dress", seed=5, resolution="tiny"),
    ]
    fast = _model_contents(GarmentSim(garments, config=cpu_config()).model)
    monkeypatch.setattr(sim_module, "_FAST_BUILD", False)
    newtons = _model_contents(GarmentSim(garments, config=cpu_config()).model)
    assert fast.keys() == newtons.keys()
    assert len(fast["particle_color_groups"]) > 1 and len(fast["edge_indices"]) > 0
    for name, want in newtons.items():
        if isinstance(want, list):
            assert len(fast[name]) == len(want), name
            for got_part, want_part in zip(fast[name], want, strict=True):
                np.testing.assert_array_equal(got_part, want_part, err_msg=name)
        elif isinstance(want, np.ndarray):
            assert fast[name].dtype == want.dtype, name
            np.testing.assert_array_equal(fast[name], want, err_msg=name)
        else:
            assert fast[name] == want, name


def test_worlds_are_coloured_apart_and_validly(two_worlds, sim):
    """Each world is coloured on its own builder: no triangle or bending edge joins two
    particles of one colour, every particle has a colour, and a single world's colouring is
    what Newton's ``ModelBuilder.color`` gives the same mesh."""
    import newton
    import warp as wp

    model = two_worlds.model
    colours = model.particle_colors.numpy()
    tris = model.tri_indices.numpy()
    edges = model.edge_indices.numpy()
    joined = np.concatenate(
        [tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [0, 2]], edges[(edges >= 0).all(1)][:, :2]]
    )
    assert (colours[joined[:, 0]] != colours[joined[:, 1]]).all()
    grouped = np.sort(np.concatenate([g.numpy() for g in model.particle_color_groups]))
    np.testing.assert_array_equal(grouped, np.arange(model.particle_count))

    one = newton.ModelBuilder()
    garment_model = sim.model
    one.add_cloth_mesh(
        pos=wp.vec3(0.0, 0.0, 0.0),
        rot=wp.quat_identity(),
        scale=1.0,
        vel=wp.vec3(0.0, 0.0, 0.0),
        vertices=[wp.vec3(*p) for p in garment_model.particle_q.numpy()],
        indices=garment_model.tri_indices.numpy().ravel().tolist(),
        density=1.0,
    )
    one.color(include_bending=sim.config.cloth.color_bending)
    newtons = np.empty(garment_model.particle_count, dtype=int)
    for colour, group in enumerate(one.particle_color_groups):
        newtons[group] = colour
    np.testing.assert_array_equal(garment_model.particle_colors.numpy(), newtons)


def test_self_friction_leaves_table_friction(top):
    """Cloth-cloth friction of its own: the table's, as Newton mixes it from the cloth's and the
    shape's coefficients in its table contacts, stays ``friction``."""
    for self_friction in (None, 0.1):
        sim = GarmentSim([top], config=cpu_config(cloth={"self_friction": self_friction}))
        sim.step(1)  # the garment lies on the table: every particle has a table contact
        friction = sim.config.cloth.friction
        assert sim.model.soft_contact_mu == pytest.approx(self_friction or friction)
        mixed = sim.solver.body_particle_contact_material_mu.numpy()
        touching = mixed[mixed > 0]
        assert len(touching) >= len(top.vertices) // 2
        np.testing.assert_allclose(touching, friction, rtol=1e-5)


def test_fling_lifts_swings_and_lays_down_a_crumpled_top(top):
    """The fling's motion as planned and measured, the garment down on the table with its
    layers in order. Whether it spreads is not asserted: on this profile a shoulder fling from
    a crumpled tiny top raises coverage in about half of the runs, with Newton's kernels and
    the contact lists alike (docs/benchmarks.md, "Per-colour contact lists"), so one seeded
    run would test the trajectory's luck; issue 11's oracle-against-random test tracks it."""
    sim = GarmentSim([top], config=cpu_config())
    sim.random_deform(2, seed=0)
    before = metrics.coverage(sim.positions()[0], top)
    q = sim.positions()[0]
    pick = q[[top.keypoints["left_shoulder"], top.keypoints["right_shoulder"]]][None]
    results = sim.fling(pick)
    assert results[0].valid, results
    m, g = results[0].measured, sim.config.gripper
    assert set(m) == {
        "hang_length",
        "lift_height",
        "lowest_point",
        "stretch",
        "reach",
        "swing_speed",
    }
    assert m["reach"] == m["hang_length"]  # fling_reach=flat: the swing sized by the flat garment
    assert m["stretch"] == pytest.approx(g.fling_stretch)  # a tiny top fits the arm span
    assert m["hang_length"] + g.fling_clearance <= m["lift_height"] <= g.fling_max_height
    assert 0.0 < m["swing_speed"] <= g.fling_speed
    q = sim.positions()[0]
    assert np.all(np.isfinite(q)) and q[:, 2].max() < 0.2, "the garment should have landed"
    assert metrics.coverage(q, top) > 0.25, (before, metrics.coverage(q, top))
    order = metrics.layer_order(top, q, exclude=sim.held_particles()[0])
    assert order.crossed == 0, f"layers passed through: {order}"


def test_a_centred_fling_lays_the_garment_down_at_the_table_centre(top):
    """``gripper.fling_centre``: the lifted garment is carried to the table's centre and laid
    there. A fling in place lays a garment centred about the grasped edge, half its length
    from where it lay; three such flings took default tops out of the camera's view
    (docs/benchmarks.md, issue 11)."""
    sim = GarmentSim([top], config=cpu_config(gripper={"fling_centre": True}))
    q = sim.positions()[0]
    pick = q[[top.keypoints["left_hem_corner"], top.keypoints["right_hem_corner"]]][None]
    result = sim.fling(pick)[0]
    assert result.valid, result
    # the grippers end half the hanging length behind the table's centre (fling_back = 0.5)
    laid_mid = result.place[:, :2].mean(axis=0)
    assert np.linalg.norm(laid_mid) == pytest.approx(0.5 * result.measured["hang_length"], abs=1e-3)
    q = sim.positions()[0]
    centre = q[:, :2].mean(axis=0)
    hem_mid = pick[0, :, :2].mean(axis=0)
    # a fling in place would have centred it about the grasped hem, 0.25 m from the centre
    assert np.linalg.norm(centre) < 0.5 * np.linalg.norm(hem_mid), (centre, hem_mid)


def test_two_arm_pick_place_folds_bottom_up(top):
    sim = GarmentSim([top], config=cpu_config())
    q = sim.positions()[0]
    kp = top.keypoints
    pick = q[[kp["left_hem_corner"], kp["right_hem_corner"]]][None]
    place = q[[kp["left_shoulder"], kp["right_shoulder"]]][None].copy()
    results = sim.pick_place(pick, place)
    assert results[0].valid, results
    q = sim.positions()[0]
    for arm, name in enumerate(("left_hem_corner", "right_hem_corner")):
        assert np.linalg.norm(q[kp[name], :2] - place[0, arm, :2]) < 0.12
    assert metrics.coverage(q, top) < 0.8


def test_rollout_animation_is_written(tmp_path, top):
    from ugm.sim.demo import write_animation

    lifted = top.vertices.copy()
    lifted[:, 2] += np.linspace(0.0, 0.3, len(lifted))
    out = write_animation([top.vertices, lifted], top, tmp_path / "roll.gif", rack=RackConfig())
    import imageio.v2 as imageio

    frames = imageio.mimread(out)
    assert len(frames) == 2 and frames[0].shape[0] > 100
    assert not np.array_equal(frames[0], frames[1])


def detected_pairs(info, tris, edges):
    """Per kind ("vt", "ee"), the detected records' buffer slots and their 4 vertices each."""

    def detected(pairs, offsets, counts, sizes, corners_of):
        pairs, offsets = pairs.numpy().reshape(-1, 2), offsets.numpy()
        counts = np.minimum(counts.numpy(), sizes.numpy())
        slots = np.concatenate(
            [o + np.arange(c) for o, c in zip(offsets[: len(counts)], counts, strict=True)]
        )
        slots = slots[pairs[slots, 1] != -1]
        return slots, corners_of(pairs[slots])

    return {
        "vt": detected(
            info.vertex_colliding_triangles,
            info.vertex_colliding_triangles_offsets,
            info.vertex_colliding_triangles_count,
            info.vertex_colliding_triangles_buffer_sizes,
            lambda p: np.column_stack([p[:, 0], tris[p[:, 1]]]),
        ),
        "ee": detected(
            info.edge_colliding_edges,
            info.edge_colliding_edges_offsets,
            info.edge_colliding_edges_count,
            info.edge_colliding_edges_buffer_sizes,
            lambda p: np.column_stack([edges[p[:, 0]], edges[p[:, 1]]]),
        ),
    }


def test_colour_contact_lists_are_newtons_pairs_forces_and_planes(two_worlds):
    """After a detection on a folded state, each colour's bucket holds exactly the detected
    pairs with a vertex of that colour; the forces over a bucket equal Newton's kernel (which
    walks every pair) up to float sums; the full truncation pass equals Newton's bit for bit."""
    import warp as wp
    from newton._src.solvers.vbd import particle_vbd_kernels as vbd

    from ugm.sim._self_contact import ColourContactLists, accumulate_listed_self_contact

    sim, rng = two_worlds, np.random.default_rng(0)
    folded = []
    for g in sim.garments:  # the right half laid over the left, 6 mm above it
        q = g.vertices.astype(np.float64).copy()
        right = q[:, 0] > 0
        q[right, 0] *= -1
        q[right, 2] += 0.006 + g.layer_gap
        folded.append(q)
    sim.set_positions(folded)
    solver, model, lists = sim.solver, sim.model, sim.solver.contact_lists
    state = sim._state_0
    solver._collision_detection_penetration_free(state)

    info, colours = solver.trimesh_collision_info, model.particle_colors.numpy()
    tris, edges = model.tri_indices.numpy(), model.edge_indices.numpy()[:, 2:4]

    kinds = {
        kind: (slots, colours[corners])
        for kind, (slots, corners) in detected_pairs(info, tris, edges).items()
    }
    # the GPU's sort counts each bucket on many lanes; 7 lanes here sort the same records
    laned = ColourContactLists(
        info, model.particle_colors, lists.all_bucket, device=sim.device, lanes=7
    )
    laned.build(solver.pos_prev_collision_detection, model.tri_indices, model.edge_indices)
    for kind, (slots, pair_colours) in kinds.items():
        assert len(slots) > 100, f"too few {kind} pairs for a test: {len(slots)}"
        for sorted_by in (lists, laned):
            start = getattr(sorted_by.buckets, f"{kind}_start").numpy()
            entries = getattr(sorted_by.buckets, f"{kind}_entries").numpy()
            for bucket in range(lists.all_bucket + 1):
                want = (
                    slots if bucket == lists.all_bucket else slots[(pair_colours == bucket).any(1)]
                )
                got = entries[start[bucket] : start[bucket + 1]]
                np.testing.assert_array_equal(
                    np.sort(got), np.sort(want), err_msg=f"{kind} {bucket}"
                )

    P, dt = model.particle_count, 1.0 / 300
    q_prev = wp.array(
        state.particle_q.numpy()
        + rng.normal(0, 1e-4 * sim.config.scale, (P, 3)).astype(np.float32),
        dtype=wp.vec3,
    )
    common = (
        solver.particle_self_contact_margin,
        model.soft_contact_ke,
        model.soft_contact_kd,
        model.soft_contact_mu,
        solver.friction_epsilon,
        solver._self_contact_edge_edge_parallel_epsilon,
    )
    for colour in range(lists.all_bucket):
        out = [(wp.zeros(P, dtype=wp.vec3), wp.zeros(P, dtype=wp.mat33)) for _ in range(2)]
        head = (q_prev, state.particle_q, model.particle_colors, model.tri_indices)
        wp.launch(
            vbd.accumulate_self_contact_force_and_hessian,
            dim=solver.particle_self_contact_evaluation_kernel_launch_size,
            inputs=[dt, colour, *head, model.edge_indices, info, *common],
            outputs=out[0],
        )
        wp.launch(
            accumulate_listed_self_contact,
            dim=lists.workers,
            inputs=[dt, colour, lists.workers, *head, model.edge_indices, info, lists.buckets]
            + [*common, model.particle_mass, -1.0],  # (no friction cap: Newton's)
            outputs=out[1],
        )
        for newtons, ours in zip(out[0], out[1], strict=True):
            newtons, ours = newtons.numpy(), ours.numpy()
            assert np.abs(newtons).max() > 0
            np.testing.assert_allclose(ours, newtons, rtol=0, atol=1e-5 * np.abs(newtons).max())

    displacement = wp.array(
        rng.normal(0, 0.005 * sim.config.scale, (P, 3)).astype(np.float32),
        dtype=wp.vec3,
    )
    ts = [wp.ones(P, dtype=float), wp.ones(P, dtype=float)]
    planes = (model.tri_indices, model.edge_indices, info)
    wp.launch(
        vbd.apply_planar_truncation_parallel_by_collision,
        dim=solver.particle_self_contact_evaluation_kernel_launch_size,
        inputs=[state.particle_q, displacement, *planes, solver.dat_conservative_bound_relaxation],
        outputs=[ts[0]],
    )
    lists.truncate(
        lists.all_bucket,
        state.particle_q,
        displacement,
        model.tri_indices,
        model.edge_indices,
        solver.dat_conservative_bound_relaxation,
        ts[1],
    )
    assert (ts[0].numpy() < 1).sum() > 10
    np.testing.assert_array_equal(ts[1].numpy(), ts[0].numpy())
    sim.reset()


def test_friction_load_caps_cloth_friction_and_nothing_else(top):
    """``cloth.self_friction_load``: with layers pressed 0.3 mm apart (inside Newton's log
    barrier) and sliding, each particle's friction (its force with friction less its force
    without) stays within mu x load x g x mass per contact it takes part in, while without the
    cap it is many times that; with friction off the cap changes nothing."""
    import warp as wp

    from ugm.sim._self_contact import accumulate_listed_self_contact
    from ugm.sim.sim import GRAVITY

    sim = GarmentSim([top], config=cpu_config())
    solver, model, lists, S = sim.solver, sim.model, sim.solver.contact_lists, sim.config.scale
    q = top.vertices.astype(np.float64).copy()  # the right half over the left, 0.3 mm above
    right = q[:, 0] > 0
    q[right, 0] *= -1
    q[right, 2] += 0.0003 + top.layer_gap
    sim.set_positions([q])
    state = sim._state_0
    solver._collision_detection_penetration_free(state)
    P, dt, load = model.particle_count, 1.0 / 300, 3.0
    slide = np.zeros((P, 3), dtype=np.float32)
    slide[right, 1] = 0.001 * S  # the top half slid 1 mm since the step began
    q_prev = wp.array(state.particle_q.numpy() - slide, dtype=wp.vec3)
    info = solver.trimesh_collision_info
    mu = model.soft_contact_mu

    def forces(mu, cap):
        total = np.zeros((P, 3))
        for colour in range(lists.all_bucket):
            f, h = wp.zeros(P, dtype=wp.vec3), wp.zeros(P, dtype=wp.mat33)
            wp.launch(
                accumulate_listed_self_contact,
                dim=lists.workers,
                inputs=[
                    dt,
                    colour,
                    lists.workers,
                    q_prev,
                    state.particle_q,
                    model.particle_colors,
                    model.tri_indices,
                    model.edge_indices,
                    info,
                    lists.buckets,
                    solver.particle_self_contact_margin,
                    model.soft_contact_ke,
                    model.soft_contact_kd,
                    mu,
                    solver.friction_epsilon,
                    solver._self_contact_edge_edge_parallel_epsilon,
                    model.particle_mass,
                    cap,
                ],
                outputs=[f, h],
            )
            total += f.numpy()
        return total

    cap = load * GRAVITY * S
    frictionless = forces(0.0, -1.0)
    np.testing.assert_array_equal(forces(0.0, cap), frictionless)
    friction = {c: np.linalg.norm(forces(mu, c) - frictionless, axis=1) for c in (-1.0, cap)}
    # contacts per particle (a vertex, a triangle's corner or an edge's end), and the bound
    tris, edges = model.tri_indices.numpy(), model.edge_indices.numpy()[:, 2:4]
    count = np.zeros(P)
    for _slots, corners in detected_pairs(info, tris, edges).values():
        np.add.at(count, corners.ravel(), 1)
    bound = mu * cap * model.particle_mass.numpy().max() * count
    assert (friction[cap] <= 1.01 * bound + 1e-6).all()
    assert (friction[-1.0] > 10 * bound).any(), "the pressed layers should carry large friction"
    with pytest.raises(ValueError, match="self_friction_load"):
        cpu_config(cloth={"self_friction_load": 1.0, "self_contact_lists": False})


def test_truncation_keeps_the_table_and_projection_keeps_the_slide(top):
    """With ``self_contact_table_plane`` a step into the table is cut at the table top; with
    projection passes the cut takes only the step's downward part, so the particle still
    slides its full way along the table (the scale alone shortens the slide too)."""
    import warp as wp

    sim = GarmentSim([top], config=cpu_config(cloth={"self_contact_table_plane": True}))
    solver, S = sim.solver, sim.config.scale
    state = sim._state_0
    solver._collision_detection_penetration_free(state)
    pos = state.particle_q
    z = pos.numpy()[:, 2]
    assert z.min() >= 0
    P = len(z)
    step = np.zeros((P, 3), dtype=np.float32)
    step[:, 0] = 0.005 * S  # 5 mm along the table
    step[:, 2] = -z - 0.01 * S  # to 1 cm below the table top
    gamma = solver.dat_conservative_bound_relaxation
    ends = {}
    for passes in (0, 2):
        displacement = wp.array(step, dtype=wp.vec3)
        ts = wp.ones(P, dtype=float)
        solver.contact_lists.truncate(
            solver.contact_lists.all_bucket,
            pos,
            displacement,
            sim.model.tri_indices,
            sim.model.edge_indices,
            gamma,
            ts,
            project_passes=passes,
            floor_z=solver.floor_z,
        )
        ends[passes] = pos.numpy() + ts.numpy()[:, None] * displacement.numpy()
    for passes, end in ends.items():
        assert end[:, 2].min() >= -1e-6 * S, f"{passes} passes: a particle below the table"
    slid = {passes: (end[:, 0] - pos.numpy()[:, 0]) / S for passes, end in ends.items()}
    # (a few particles also have in-sheet contacts, whose planes take part of their slide)
    assert slid[0].mean() < 0.002, "the scaled step should have lost most of its slide"
    assert np.median(slid[2]) == pytest.approx(0.005, abs=1e-6) and slid[2].mean() > 0.0045
    with pytest.raises(ValueError, match="self_contact_projection_passes=-1"):
        SimConfig.from_dict({"cloth": {"self_contact_projection_passes": -1}})


def test_audit_counts_what_a_speed_up_must_not_give_away(tmp_path, capsys):
    """``python -m ugm.sim.audit`` from the flat state (no crumple): a fling of a flat top
    keeps its layers in order, lands and does not diverge; the rows and the summary agree."""
    import json

    from ugm.sim import audit

    out, png = tmp_path / "audit.json", tmp_path / "audit.png"
    audit.main(
        ["--device", "cpu", "--profile", "cpu", "--resolution", "tiny", "--worlds", "1",
         "--moves", "0", "--fall-seconds", "0.3", "--set", "camera.resolution=96",
         "--out", str(out), "--png", str(png)]
    )  # fmt: skip
    [row] = json.loads(out.read_text())
    assert row["fling_valid"] and not row["diverged"], row
    assert row["crossed_after_crumple"] == row["crossed_after_fling"] == 0, row
    assert row["crossed_after_drop"] == 0 and not row["pinned"], row
    assert row["intersections_after_crumple"] == 0, row  # the flat state
    assert row["intersections_after_fling"] == row["intersections_after_drop"] == 0, row
    assert row["moving_after_drop"] == (row["mean_speed_after_drop"] > 0.02), row
    assert png.stat().st_size > 0
    table = capsys.readouterr().out
    assert "| flung garment pinned in mid-air | 0 | 1 |" in table
    for phase in ("crumpled", "flung", "dropped"):  # a line as each phase ends
        assert f"round 1/1: {phase}" in table
    checks = dict(
        (name, (failed, n)) for name, failed, n in audit.summary([row, {**row, "pinned": True}])
    )
    assert checks["flung garment pinned in mid-air"] == (1, 2)


@pytest.mark.slow
def test_touching_layers_come_to_rest_after_a_move():
    """After a self-play move the default profile's cloth comes to rest: touching layers do
    not jitter (with Newton's friction smoothing left at 1e-2 of its centimetre units,
    0.1 mm/s, the mean particle speed stayed near 0.1 m/s for seconds). ~2 min on 2 cores."""
    cfg = sim_config("default", device="cpu")
    assert cfg.cloth.friction_epsilon == pytest.approx(0.01)
    top = make_garment("tops", seed=3, resolution="tiny")
    sim = GarmentSim([top], config=cfg)
    assert sim.solver.friction_epsilon == pytest.approx(0.01 * cfg.scale)  # Newton's units
    pick, place = sim._random_pick_place(0, sim.positions()[0], np.random.default_rng([1, 3, 0]))
    sim.pick_place(pick[None], place[None], settle=False)
    settled = sim.settle(max_frames=cfg.settle_frames)
    assert settled < cfg.settle_frames, "the largest particle never slowed below settle_speed"
    mean_speed = []
    for _ in range(20):
        sim.step(1)
        mean_speed.append(np.linalg.norm(sim.velocities()[0], axis=1).mean())
    assert np.mean(mean_speed) < 0.03, f"mean particle speed {np.mean(mean_speed):.3f} m/s"

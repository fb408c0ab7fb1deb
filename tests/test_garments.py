"""Procedural garments: mesh validity, determinism, I/O, template frame, errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from ugm.garments import CATEGORIES, Garment, make_garment, shape_params

SEEDS = range(12)


def min_angle_deg(vertices: np.ndarray, faces: np.ndarray) -> float:
    p = vertices[faces].astype(np.float64)  # (F, 3, 3)
    u = np.roll(p, -1, axis=1) - p
    w = np.roll(p, 1, axis=1) - p
    cos = (u * w).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1))
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).min())


def signed_areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) signed area of each face's x, y projection."""
    p, q, r = (points[faces[:, k], :2].astype(np.float64) for k in range(3))
    return (q - p)[:, 0] * (r - p)[:, 1] - (q - p)[:, 1] * (r - p)[:, 0]


def edge_face_counts(faces: np.ndarray) -> np.ndarray:
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    return np.unique(edges, axis=0, return_counts=True)


@pytest.fixture(scope="module", params=CATEGORIES)
def tiny_garments(request) -> list[Garment]:
    return [make_garment(request.param, seed=s, resolution="tiny") for s in SEEDS]


def test_mesh_fits_a_cloth_solver(tiny_garments):
    for g in tiny_garments:
        assert len(g.vertices) <= 500, g
        assert g.vertices.dtype == np.float32 and g.vertices.shape[1] == 3
        assert g.faces.dtype == np.int32 and g.faces.shape[1] == 3
        assert min_angle_deg(g.vertices, g.faces) >= 20.0, g
        _, counts = edge_face_counts(g.faces)
        assert counts.max() <= 2, f"{g}: an edge in {counts.max()} faces"
        mesh = trimesh.Trimesh(g.vertices, g.faces, process=False)
        assert len(mesh.split(only_watertight=False)) == 1, g
        assert mesh.is_winding_consistent, g
        # near-uniform edges: the mean is the target, few are far from it
        e = mesh.edges_unique_length / g.edge_length
        assert 0.9 < e.mean() < 1.1 and np.percentile(e, 1) > 0.45, g


def test_default_resolution_size():
    for category in CATEGORIES:
        for seed in range(3):
            g = make_garment(category, seed=seed)
            assert 1500 <= len(g.vertices) <= 5000, g
            assert min_angle_deg(g.vertices, g.faces) >= 20.0


def test_double_layer_shell_is_open_only_at_openings(tiny_garments):
    for g in tiny_garments:
        edges, counts = edge_face_counts(g.faces)
        rim = edges[counts == 1]
        # every rim edge belongs to one layer only: openings are not sewn
        assert not np.any(g.on_seam[rim[:, 0]] & g.on_seam[rim[:, 1]]), g
        front, back = g.layer == 1, (g.layer == 0) & ~g.on_seam
        assert np.allclose(g.vertices[back, 2], 0.0)
        assert np.allclose(g.vertices[front, 2], g.layer_gap)
        assert np.allclose(g.vertices[g.on_seam, 2], g.layer_gap / 2)
        # front faces point up, back faces down
        normals = trimesh.Trimesh(g.vertices, g.faces, process=False).face_normals
        face_front = (g.layer[g.faces] == 1).any(axis=1)
        assert np.all(normals[face_front, 2] > 0.9) and np.all(normals[~face_front, 2] < -0.9)


def test_openings_per_category():
    """Count the rim loops: tops/dress have neck, hem and two cuffs (or armholes) per layer,
    trousers have waist and two leg openings per layer."""
    expected = {"tops": 8, "dress": 8, "trousers": 6}
    for category, n_loops in expected.items():
        g = make_garment(category, seed=3, resolution="tiny")
        mesh = trimesh.Trimesh(g.vertices, g.faces, process=False)
        rim = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
        graph = trimesh.graph.nx.Graph()
        graph.add_edges_from(mesh.edges_sorted[rim])
        loops = list(trimesh.graph.nx.connected_components(graph))
        # the two copies of one opening meet at its seam corners: one rim component each
        assert len(loops) == n_loops // 2, (category, len(loops))


def test_deterministic_per_seed_and_seeds_differ():
    for category in CATEGORIES:
        a = make_garment(category, seed=7, resolution="tiny")
        b = make_garment(category, seed=7, resolution="tiny")
        c = make_garment(category, seed=8, resolution="tiny")
        assert a == b
        assert a.shape != c.shape
        assert not (len(a.vertices) == len(c.vertices) and np.allclose(a.vertices, c.vertices))


def test_save_load_round_trip(tmp_path):
    for category in CATEGORIES:
        g = make_garment(category, seed=1, resolution="tiny")
        path = g.save(tmp_path / f"{category}.npz")
        back = Garment.load(path)
        assert back == g
        for name in ("vertices", "faces", "template", "parts", "layer", "on_seam", "skeleton"):
            assert getattr(back, name).dtype == getattr(g, name).dtype
        with np.load(path, allow_pickle=False) as data:  # no pickled objects inside
            assert set(data.files) >= {"meta", "vertices", "faces"}
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing\.npz"):
        Garment.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a garment file"):
        Garment.load(tmp_path / "other.npz")


def test_to_trimesh():
    g = make_garment("tops", seed=0, resolution="tiny")
    mesh = g.to_trimesh()
    assert len(mesh.vertices) == len(g.vertices) and len(mesh.faces) == len(g.faces)
    assert mesh.visual.vertex_colors.shape == (len(g.vertices), 4)


@pytest.mark.parametrize("category", CATEGORIES)
def test_keypoint_template_consistency(category):
    """A keypoint sits at nearly the same template place on every garment of the category
    (the sleeve end of sleeved tops whatever the sleeve length)."""
    garments = [make_garment(category, seed=s, resolution="tiny") for s in range(20)]
    sleeved = [g for g in garments if g.shape.get("sleeve_length", 1.0) > 0]
    names = garments[0].keypoints.keys()
    for name in names:
        group = sleeved if "sleeve" in name else garments
        tpl = np.stack([g.template[g.keypoints[name]] for g in group])
        spread = np.linalg.norm(tpl - tpl.mean(axis=0), axis=1).max()
        assert spread < 0.12, f"{category} {name}: template spread {spread:.3f}"
    # while the garments' real positions vary a lot
    xy = np.stack([g.vertices[g.keypoints[next(iter(names))], :2] for g in garments])
    assert np.linalg.norm(xy - xy.mean(0), axis=1).max() > 0.03


def test_template_frame_is_smooth_and_layered(tiny_garments):
    for g in tiny_garments:
        assert np.all(np.abs(g.template[:, :2]) <= 1.2)
        assert set(np.unique(g.template[:, 2])) <= {-1.0, 0.0, 1.0}
        assert np.all(g.template[g.layer == 1, 2] == 1.0)
        # the map from the flat state to the template keeps (almost) every face's orientation:
        # harmonic interpolation onto the non-convex canonical outline folds a few faces at
        # the armpits and the crotch, nowhere else
        folded = np.sign(signed_areas(g.template, g.faces)) != np.sign(
            signed_areas(g.vertices, g.faces)
        )
        assert folded.mean() < 0.03, g


def test_skeleton_is_ordered_and_covers(tiny_garments):
    from ugm.garments._src.make import _canonical

    for g in tiny_garments:
        assert g.skeleton.dtype == np.int32 and 1 <= len(g.skeleton) <= 50
        assert np.all((-1 <= g.skeleton) & (g.skeleton < len(g.vertices)))
        half = len(g.skeleton) // 2
        front, back = g.skeleton[:half], g.skeleton[half:]
        on_front = (g.layer[front] == 1) | g.on_seam[front]
        on_back = g.layer[back] == 0
        assert on_front[front >= 0].all() and on_back[back >= 0].all()
        # every skeleton point lies near its target place, or is marked missing (-1)
        targets = _canonical(g.category).skeleton_targets
        found = g.skeleton >= 0
        gap = np.linalg.norm(g.template[g.skeleton[found], :2] - targets[found, :2], axis=1)
        assert gap.max() < 0.15, (g, gap.max())  # before: up to 0.5 on sleeveless tops
        sleeveless = g.shape.get("sleeve_length", 1.0) == 0
        assert found.all() != sleeveless, g  # only a sleeveless top lacks places (its sleeves)
    full = [g for g in tiny_garments if g.shape.get("sleeve_length", 1.0) > 0]
    tpl = np.stack([g.template[g.skeleton, :2] for g in full])  # (G, K, 2)
    spread = np.linalg.norm(tpl - tpl.mean(axis=0), axis=-1)
    assert np.median(spread) < 0.06


def test_parts_and_keypoint_names():
    upper = [
        "left_shoulder",
        "right_shoulder",
        "left_sleeve_end",
        "right_sleeve_end",
        "left_armpit",
        "right_armpit",
        "left_hem_corner",
        "right_hem_corner",
        "neck_front_center",
        "neck_back_center",
    ]
    required = {
        "tops": upper,
        "dress": [*upper, "skirt_hem_center"],
        "trousers": [
            "left_waist_corner",
            "right_waist_corner",
            "crotch",
            "left_leg_outer_hem",
            "right_leg_outer_hem",
            "left_leg_inner_hem",
            "right_leg_inner_hem",
        ],
    }
    for category, names in required.items():
        g = make_garment(
            category,
            seed=2,
            resolution="tiny",
            **({} if category == "trousers" else {"sleeve_length": 0.5}),
        )
        assert set(names) <= set(g.keypoints)
        # the garment's own left lies at +x (front up, neck or waist towards +y)
        left = [n for n in names if n.startswith("left_")]
        for n in left:
            right = n.replace("left_", "right_")
            assert g.vertices[g.keypoints[n], 0] > g.vertices[g.keypoints[right], 0]
        assert g.parts.shape == (len(g.vertices),)
        assert set(np.unique(g.parts)) == set(range(len(g.part_names)))
    tank = make_garment("tops", seed=2, resolution="tiny", sleeve_length=0.0)
    assert set(np.unique(tank.parts)) == {0}
    assert tank.keypoints["left_sleeve_end"] != tank.keypoints["left_shoulder"]


def test_shape_parameters_documented_and_respected():
    for category in CATEGORIES:
        params = shape_params(category)
        assert len(params) >= 8
        for p in params.values():
            assert p.low < p.high and p.doc
        g = make_garment(category, seed=5, resolution="tiny")
        for name, value in g.shape.items():
            p = params[name]
            assert p.low <= value <= p.high or (p.zero_allowed and value == 0.0)
    long_sleeve = make_garment("tops", seed=0, resolution="tiny", sleeve_length=0.6)
    assert long_sleeve.shape["sleeve_length"] == 0.6
    width = np.ptp(long_sleeve.vertices[:, 0])
    assert width > 0.9  # long sleeves spread far past the body


def test_errors_name_the_input():
    with pytest.raises(ValueError, match=r"unknown garment category 'jacket'.*tops"):
        make_garment("jacket", seed=0)
    with pytest.raises(ValueError, match=r"sleeve_length=2.0.*out of range.*0.06, 0.7"):
        make_garment("tops", seed=0, sleeve_length=2.0)
    with pytest.raises(ValueError, match=r"sleeve_length=0.03"):
        make_garment("tops", seed=0, sleeve_length=0.03)
    with pytest.raises(ValueError, match=r"unknown tops shape parameter.*'leg_length'.*valid"):
        make_garment("tops", seed=0, leg_length=0.5)
    with pytest.raises(ValueError, match="resolution"):
        make_garment("tops", seed=0, resolution="huge")
    with pytest.raises(ValueError, match="resolution"):
        make_garment("tops", seed=0, resolution=5.0)
    with pytest.raises(ValueError, match="shoulder_width must exceed neck_width"):
        make_garment(
            "tops",
            seed=0,
            **{name: p.low for name, p in shape_params("tops").items()}
            | {"neck_width": 0.26, "shoulder_width": 0.26},
        )
    with pytest.raises(ValueError, match="nan"):
        make_garment("dress", seed=0, skirt_length=float("nan"))

"""ugm-import: garment meshes from files become garments like procedural ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
import trimesh
from scipy.spatial import cKDTree

from ugm.garments import Garment, GarmentImportError, import_garment, make_garment
from ugm.garments._src.mesh import MIN_ANGLE_GUARANTEE_DEG, _min_angle_deg
from ugm.garments.bench_import import TSHIRT, procedural_mesh, tshirt_mesh, turned, write_usd
from ugm.garments.import_cli import main as import_main

EDGE = 0.03  # m: fine enough that a keypoint's vertex sits within a few cm of its place


def keypoint_errors(imported: Garment, original: Garment) -> dict[str, float]:
    """Distance (m) of each keypoint of the import from the same keypoint of the original,
    both flat and centred on their outline's box."""
    return {
        name: float(np.linalg.norm(imported.vertices[v, :2] - original.vertices[vid, :2]))
        for name, vid in original.keypoints.items()
        for v in [imported.keypoints[name]]
    }


def template_error(imported: Garment, original: Garment) -> float:
    """Median template-coordinate distance between each front vertex of the original and the
    import's front vertex at the same flat place (template units: the reference spans 2)."""
    mine = imported.layer == 1
    theirs = original.layer == 1
    _, nearest = cKDTree(imported.vertices[mine, :2]).query(original.vertices[theirs, :2])
    diff = imported.template[mine][nearest, :2] - original.template[theirs, :2]
    return float(np.median(np.linalg.norm(diff, axis=1)))


def check_mesh(g: Garment) -> None:
    """The mesh is what the simulator takes: one component, manifold, the angle bound."""
    mesh = trimesh.Trimesh(g.vertices, g.faces, process=False)
    edges = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert counts.max() <= 2
    assert len(mesh.split(only_watertight=False)) == 1
    assert _min_angle_deg(g.vertices[:, :2].astype(np.float64), g.faces) >= MIN_ANGLE_GUARANTEE_DEG
    assert np.ptp(g.vertices[:, 2]) == pytest.approx(g.layer_gap, rel=1e-4)  # flat
    assert (
        len(g.skeleton)
        and set(g.keypoints)
        and set(np.unique(g.parts)) <= set(range(len(g.part_names)))
    )


@pytest.fixture(scope="module")
def worn_top(tmp_path_factory):
    """A sleeved procedural top exported worn-like (puffed 4 cm), in cm, turned, as .obj."""
    original = make_garment("tops", seed=3, resolution=EDGE)
    path = tmp_path_factory.mktemp("import") / "top.obj"
    procedural_mesh(original, puff=0.04, seed=1).export(path)
    return original, path


def test_worn_procedural_top_comes_back_with_its_own_template(worn_top):
    original, path = worn_top
    imported, report = import_garment(path, category="tops", resolution=EDGE)
    assert report.metres_per_unit == 0.01
    assert any("duplicate vertices" in note for note in report.notes)
    assert report.openings == 4
    errors = keypoint_errors(imported, original)
    assert np.median(list(errors.values())) < 0.02, errors
    assert max(errors.values()) < 0.06, errors
    assert template_error(imported, original) < 0.05
    check_mesh(imported)
    assert imported.source.startswith("top.obj sha1:")


def test_usd_trousers_in_mm(tmp_path):
    pytest.importorskip("pxr")
    original = make_garment("trousers", seed=2, resolution=EDGE)
    mesh = procedural_mesh(original, scale=1000.0, seed=4)
    path = write_usd(mesh, tmp_path / "trousers.usda", metres_per_unit=0.001)
    imported, report = import_garment(path, category="trousers", resolution=EDGE)
    assert report.metres_per_unit == 0.001
    errors = keypoint_errors(imported, original)
    assert max(errors.values()) < 0.04, errors
    check_mesh(imported)


def test_tshirt_ugm_did_not_make_as_glb(tmp_path):
    """A hand-drawn T-shirt slab (closed sides, puffed), written in metres as glTF: the
    import finds its corners where they were drawn."""
    path = tmp_path / "tshirt.glb"
    turned(tshirt_mesh(), 5).export(path)
    g, report = import_garment(path, category="tops", resolution=EDGE)
    assert report.metres_per_unit == 1.0
    drawn = np.array(list(TSHIRT.values()))
    centre = (drawn.min(0) + drawn.max(0)) / 2
    for name in ("left_armpit", "right_armpit", "left_hem_corner", "right_hem_corner"):
        found = g.vertices[g.keypoints[name], :2]
        assert np.linalg.norm(found - (np.array(TSHIRT[name]) - centre)) < 0.03, name
    cuff = (np.array(TSHIRT["left_cuff_top"]) + TSHIRT["left_cuff_bottom"]) / 2 - centre
    assert np.linalg.norm(g.vertices[g.keypoints["left_sleeve_end"], :2] - cuff) < 0.04
    check_mesh(g)


def test_cli_writes_garment_and_picture(worn_top, tmp_path, capsys):
    _, path = worn_top
    out, picture = tmp_path / "top.npz", tmp_path / "top.png"
    code = import_main(
        [
            str(path),
            "--category",
            "tops",
            "--resolution",
            "tiny",
            "--out",
            str(out),
            "--picture",
            str(picture),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert Garment.load(out).category == "tops" and picture.stat().st_size > 10_000


def _write(mesh: trimesh.Trimesh, path):
    mesh.export(path)
    return path


@pytest.mark.parametrize(
    ("name", "make", "kwargs", "message"),
    [
        ("missing.obj", None, {}, "no such file"),
        ("shirt.fbx", lambda p: p.write_text("x"), {}, "unsupported format '.fbx'"),
        ("empty.obj", lambda p: p.write_text("v 0 0 0\nv 1 0 0\n"), {}, "holds no triangles"),
        ("huge.obj", lambda p: _write(tshirt_mesh(), p), {"units": "mm"}, "absurd size"),
        ("top.obj", lambda p: _write(tshirt_mesh(), p), {"category": "trousers"}, "does not fit"),
    ],
)
def test_bad_meshes_are_refused_by_name(tmp_path, name, make, kwargs, message):
    path = tmp_path / name
    if make is not None:
        make(path)
    with pytest.raises(GarmentImportError, match=message) as info:
        import_garment(path, **{"category": "tops", "resolution": "tiny", **kwargs})
    assert str(path) in str(info.value)


def test_two_garments_in_one_file(tmp_path):
    one = tshirt_mesh()
    two = one.copy()
    two.apply_translation([1.5, 0.0, 0.0])
    path = _write(trimesh.util.concatenate([one, two]), tmp_path / "two.ply")
    with pytest.raises(GarmentImportError, match="several garments in one file"):
        import_garment(path, category="tops", resolution="tiny")


def test_non_manifold_beyond_repair(tmp_path):
    mesh = tshirt_mesh()
    edges = mesh.edges_unique[::3]  # a fin of two more faces on every third edge
    apex = mesh.vertices[edges].mean(axis=1) + [0.0, 0.0, 0.05]
    ids = len(mesh.vertices) + np.arange(len(edges))
    fins = np.concatenate([np.c_[edges, ids], np.c_[edges[:, ::-1], ids + len(edges)]])
    vertices = np.concatenate([mesh.vertices, apex, apex + [0.0, 0.0, 0.02]])
    path = _write(
        trimesh.Trimesh(vertices, np.concatenate([mesh.faces, fins]), process=False),
        tmp_path / "fins.obj",
    )
    with pytest.raises(GarmentImportError, match="non-manifold beyond repair"):
        import_garment(path, category="tops", resolution="tiny")


def test_imported_garments_are_a_split_of_the_garment_set(worn_top, tmp_path):
    from conftest import compose_train
    from ugm.data import garment_set_from_config

    source = tmp_path / "imports"
    source.mkdir()
    assert (
        import_main(
            [
                str(worn_top[1]),
                "--category",
                "tops",
                "--resolution",
                "tiny",
                "--out",
                str(source / "top.npz"),
            ]
        )
        == 0
    )
    cfg = compose_train(
        "experiment=cpu",
        f"paths.data_dir={tmp_path / 'data'}",
        "data.garments.train=1",
        "data.garments.val=0",
        f"data.garments.source={source}",
    )
    garments = garment_set_from_config(cfg, progress=False)
    assert garments.splits["test"] == [source / "top.npz"] and len(garments.splits["train"]) == 1
    assert garments.name.startswith(f"{garments.directory.name}+imports-")
    assert garments.load("test")[0].source.startswith("top.obj")
    cfg.category.name = "dress"
    with pytest.raises(ValueError, match="is tops, the set is dress"):
        garment_set_from_config(cfg, progress=False)


def test_evaluations_on_imported_garments_get_their_own_run_directory():
    """ugm-evaluate resumes from its run directory, so one on imported garments must not share
    the procedural run's (it would be refused as a run of other settings)."""
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    import ugm.tasks.cli  # noqa: F401  (the run directory's resolvers)

    dirs = []
    with initialize_config_module(config_module="ugm.conf", version_base="1.3"):
        for source in ([], ["data.garments.source=/data/imports"]):
            cfg = compose("evaluate", overrides=source, return_hydra_config=True)
            dirs.append(Path(OmegaConf.select(cfg, "hydra.run.dir")))
    assert dirs[0].parent.name == "tops-default"
    assert dirs[1].parent.name == "tops-default+imports-test" and dirs[0].name == dirs[1].name


@pytest.mark.slow
def test_imported_garment_simulates(worn_top):
    from test_sim import cpu_config
    from ugm.sim import GarmentSim

    imported, _ = import_garment(worn_top[1], category="tops", resolution="tiny")
    sim = GarmentSim([imported], config=cpu_config())
    result = sim.drop(height=0.3, seed=0)[0]
    assert result.valid, result.reason
    q = sim.positions()[0]
    assert np.all(np.isfinite(q)) and q[:, 2].max() < 0.2


def test_flat_single_layer_panel_in_mm(tmp_path):
    """A flat pattern piece: one layer, no openings drawn, an .stl in millimetres."""
    outline = shapely.Polygon(list(TSHIRT.values()))
    v, f = trimesh.creation.triangulate_polygon(
        outline, engine="triangle", triangle_args="pqa0.001"
    )
    path = tmp_path / "panel.stl"
    trimesh.Trimesh(np.c_[v, np.zeros(len(v))] * 1000.0, f).export(path)
    g, report = import_garment(path, category="tops", resolution="tiny")
    assert report.metres_per_unit == 0.001 and report.openings == 1
    width = np.ptp(g.vertices[:, 0])
    assert width == pytest.approx(np.ptp(np.array(list(TSHIRT.values()))[:, 0]), abs=0.01)
    check_mesh(g)

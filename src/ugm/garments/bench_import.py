"""``python -m ugm.garments.bench_import``: procedural garments exported the way other tools
write them (centimetres, turned, every face with its own vertices, worn-like puffed) and imported
again: how close each keypoint and template coordinate comes back, and the time an import takes.

Also the mesh writers of the import tests: those exports, a T-shirt that ugm did not make, USD.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely
import trimesh

# A T-shirt outline drawn by hand (m, neck at the top, ccw), and which of its edges are open.
TSHIRT = {
    "right_hem_corner": (-0.26, -0.70),
    "left_hem_corner": (0.26, -0.70),
    "left_armpit": (0.26, -0.22),
    "left_cuff_bottom": (0.45, -0.31),
    "left_cuff_top": (0.53, -0.15),
    "left_shoulder": (0.22, -0.03),
    "left_neck_side": (0.09, 0.0),
    "neck_front": (0.0, -0.07),
    "right_neck_side": (-0.09, 0.0),
    "right_shoulder": (-0.22, -0.03),
    "right_cuff_top": (-0.53, -0.15),
    "right_cuff_bottom": (-0.45, -0.31),
    "right_armpit": (-0.26, -0.22),
}
_OPEN = [(0, 1), (3, 4), (6, 7), (7, 8), (10, 11)]  # hem, cuffs, neck: indices into TSHIRT


def turned(mesh: trimesh.Trimesh, seed: int) -> trimesh.Trimesh:
    """A copy turned by a random rotation."""
    out = mesh.copy()
    out.apply_transform(
        trimesh.transformations.random_rotation_matrix(np.random.default_rng(seed).random(3))
    )
    return out


def procedural_mesh(garment, *, puff: float = 0.0, scale: float = 100.0, seed: int = 0):
    """A procedural garment as another tool would export it: ``scale`` units per metre
    (centimetres), turned at random, every face with its own vertices; ``puff`` m pushes the
    layers apart inside (worn-like, thick in the middle, the outline unchanged)."""
    v = garment.vertices.astype(np.float64).copy()
    if puff:
        rim = v[garment.on_seam, :2]
        d = np.min(np.linalg.norm(v[:, None, :2] - rim[None], axis=-1), axis=1)
        bulge = puff * np.minimum(d / 0.1, 1.0)
        v[:, 2] += np.where(garment.layer == 1, bulge, -bulge) * ~garment.on_seam
    mesh = turned(trimesh.Trimesh(v * scale, garment.faces, process=False), seed)
    mesh.unmerge_vertices()
    return mesh


def tshirt_mesh(*, thickness: float = 0.06, puff: float = 0.03) -> trimesh.Trimesh:
    """A T-shirt ugm did not make: the hand-drawn outline extruded into a closed slab, puffed,
    with its hem, cuffs and neck cut open (metres, front towards +z)."""
    outline = np.array(list(TSHIRT.values()))
    slab = trimesh.creation.extrude_polygon(shapely.Polygon(outline), thickness)
    slab = slab.subdivide_to_size(0.03)
    slab = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(slab.vertices, slab.faces, 0.03))
    slab.merge_vertices()
    centres = slab.triangles_center
    wall = np.abs(slab.face_normals[:, 2]) < 1e-6
    cut = np.zeros(len(slab.faces), dtype=bool)
    for a, b in _OPEN:
        segment = shapely.LineString([outline[a], outline[b]])
        cut |= wall & (shapely.distance(shapely.points(centres[:, :2]), segment) < 1e-6)
    slab.update_faces(~cut)
    slab.remove_unreferenced_vertices()
    v = slab.vertices.copy()
    d = shapely.distance(shapely.points(v[:, :2]), shapely.Polygon(outline).exterior)
    side = np.sign(v[:, 2] - thickness / 2)
    v[:, 2] += side * puff * np.minimum(d / 0.1, 1.0)
    return trimesh.Trimesh(v - [0, 0, thickness / 2], slab.faces, process=False)


def write_usd(mesh: trimesh.Trimesh, path: Path, *, metres_per_unit: float, up: str = "Y") -> Path:
    """``mesh`` (already in the stage's units) as one UsdGeom.Mesh under an Xform."""
    from pxr import Gf, Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, metres_per_unit)
    UsdGeom.SetStageUpAxis(stage, up)
    xform = UsdGeom.Xform.Define(stage, "/World")
    xform.AddTranslateOp().Set(Gf.Vec3d(10.0, 0.0, 5.0))
    prim = UsdGeom.Mesh.Define(stage, "/World/garment")
    prim.GetPointsAttr().Set([Gf.Vec3f(*map(float, p)) for p in mesh.vertices])
    prim.GetFaceVertexCountsAttr().Set([3] * len(mesh.faces))
    prim.GetFaceVertexIndicesAttr().Set([int(i) for i in mesh.faces.ravel()])
    stage.GetRootLayer().Save()
    return path


def main(argv: list[str] | None = None) -> None:
    from scipy.spatial import cKDTree

    from ugm.garments import CATEGORIES, import_garment, make_garment

    parser = argparse.ArgumentParser(prog="python -m ugm.garments.bench_import")
    parser.add_argument("-n", type=int, default=6, help="garments per category (seeds 1000..)")
    parser.add_argument("--edge", type=float, default=0.025, help="edge length, m")
    parser.add_argument("--categories", nargs="+", default=list(CATEGORIES), choices=CATEGORIES)
    args = parser.parse_args(argv)
    print(
        "| category | garments | refused | keypoint error median / max (cm) | "
        "template error median | outline fit max | CPU s / import |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for category in args.categories:
            kp, tpl, fits, seconds, refused = [], [], [], [], []
            for seed in range(1000, 1000 + args.n):
                original = make_garment(category, seed=seed, resolution=args.edge)
                path = Path(tmp) / f"{category}{seed}.obj"
                procedural_mesh(original, puff=0.04, seed=seed).export(path)
                start = time.process_time()
                try:
                    imported, report = import_garment(path, category=category, resolution=args.edge)
                except ValueError as error:  # a refusal (GarmentImportError or no fit): count, show
                    refused.append(seed)
                    print(f"<!-- {category} seed {seed} refused: {error} -->", flush=True)
                    continue
                seconds.append(time.process_time() - start)
                fits.append(report.fit)
                for name, vid in original.keypoints.items():
                    d = imported.vertices[imported.keypoints[name], :2] - original.vertices[vid, :2]
                    kp.append(float(np.linalg.norm(d)))
                mine, theirs = imported.layer == 1, original.layer == 1
                _, near = cKDTree(imported.vertices[mine, :2]).query(original.vertices[theirs, :2])
                diff = imported.template[mine][near, :2] - original.template[theirs, :2]
                tpl.append(float(np.median(np.linalg.norm(diff, axis=1))))
            if not seconds:
                print(f"| {category} | {args.n} | {len(refused)} | - | - | - | - |")
                continue
            print(
                f"| {category} | {args.n} | {len(refused)} | {100 * np.median(kp):.1f} / "
                f"{100 * np.max(kp):.1f} | {np.median(tpl):.3f} | {max(fits):.4f} | "
                f"{np.mean(seconds):.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()

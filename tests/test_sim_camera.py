"""The top-down ray-cast camera: mask area, traced vertices, visibility, depth, rigid motion."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from ugm.garments import make_garment
from ugm.sim.camera import CameraConfig, Observation, TopDownCamera

CONFIG = CameraConfig(height=1.5, resolution=128)
N_POINTS = 600


@pytest.fixture(scope="module")
def garment():
    return make_garment("tops", seed=1, resolution="tiny")


@pytest.fixture(scope="module")
def camera():
    return TopDownCamera(CONFIG)


@pytest.fixture(scope="module")
def flat(camera, garment) -> Observation:
    (obs,) = camera.observe([garment.vertices], [garment.faces], N_POINTS, seed=0)
    return obs


def silhouette_area(garment) -> float:
    """Area of the union of the garment's triangles seen from above, m²."""
    tris = garment.vertices[garment.faces][:, :, :2].astype(np.float64)
    return shapely.union_all([shapely.Polygon(t) for t in tris]).area


def test_observation_shapes(flat, garment):
    res = CONFIG.resolution
    assert flat.points.shape == (N_POINTS, 3) and flat.points.dtype == np.float32
    assert flat.vertex_ids.shape == (N_POINTS,) and flat.vertex_ids.dtype == np.int64
    assert flat.visible.shape == (len(garment.vertices),) and flat.visible.dtype == np.bool_
    assert flat.depth.shape == (res, res) and flat.depth.dtype == np.float32
    assert flat.mask.shape == (res, res) and flat.mask.dtype == np.bool_
    assert np.all(np.isinf(flat.depth[~flat.mask])) and np.all(np.isfinite(flat.depth[flat.mask]))
    assert len(np.unique(flat.points, axis=0)) == N_POINTS  # without replacement


def test_mask_area_is_the_garment_area(camera, flat, garment):
    footprint = camera.pixel_footprint(CONFIG.height - garment.layer_gap / 2)
    area = flat.mask.sum() * footprint**2
    assert area == pytest.approx(silhouette_area(garment), rel=0.03)


def test_points_lie_on_the_mesh(flat, garment):
    near = np.linalg.norm(flat.points - garment.vertices[flat.vertex_ids], axis=1)
    assert near.max() <= garment.edge_length
    assert np.all((flat.points[:, 2] > -1e-5) & (flat.points[:, 2] < garment.layer_gap + 1e-5))
    # seen from above, the flat garment shows its front layer (the back only through the neck)
    assert np.mean(garment.layer[flat.vertex_ids] == 1) > 0.8


def test_barycentrics_rebuild_the_points(camera, garment):
    moved = garment.vertices * [1.0, 1.0, 1.0] + [0.0, 0.0, 0.2]
    moved[:, 0] += 0.3 * moved[:, 1] ** 2  # bend it so a rigid map would not do
    (obs,) = camera.observe([moved], [garment.faces], N_POINTS, seed=3)
    corners = garment.faces[obs.face_ids]  # (N, 3)
    assert obs.barycentrics.shape == (N_POINTS, 3) and obs.face_ids.dtype == np.int64
    assert np.all(obs.barycentrics >= -1e-5) and np.allclose(obs.barycentrics.sum(1), 1, atol=1e-5)
    rebuilt = (obs.barycentrics[:, :, None] * moved[corners]).sum(1)
    assert np.abs(rebuilt - obs.points).max() < 1e-4
    heaviest = corners[np.arange(N_POINTS), obs.barycentrics.argmax(1)]
    assert np.array_equal(heaviest, obs.vertex_ids)


def test_depth_is_height_minus_z(camera, flat):
    uv = camera.project(flat.points)
    rows, cols = np.floor(uv[:, 1]).astype(int), np.floor(uv[:, 0]).astype(int)
    assert np.all(flat.mask[rows, cols])
    np.testing.assert_allclose(flat.depth[rows, cols], CONFIG.height - flat.points[:, 2], atol=1e-5)


def test_visibility_in_the_flat_state(flat, garment):
    front = (garment.layer == 1) & ~garment.on_seam
    back = (garment.layer == 0) & ~garment.on_seam
    assert flat.visible[front].mean() > 0.98
    assert flat.visible[back].mean() < 0.1
    # a point traces to a hidden vertex only at the rim of an opening (here the neck)
    assert flat.visible[flat.vertex_ids].mean() > 0.97


def test_image_orientation(camera):
    c = CONFIG.resolution / 2
    uv = camera.project(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]))
    np.testing.assert_allclose(uv[0], [c, c])
    assert uv[1, 0] > c and uv[1, 1] == pytest.approx(c)  # +x to the right
    assert uv[2, 1] < c and uv[2, 0] == pytest.approx(c)  # +y up (smaller row)
    pts = np.random.default_rng(0).uniform(-0.4, 0.4, size=(20, 3))
    ray = camera.pixel_to_ray(camera.project(pts))
    to_pts = pts - camera.centre
    np.testing.assert_allclose(ray, to_pts / np.linalg.norm(to_pts, axis=1, keepdims=True))
    assert np.isnan(camera.project(np.array([[0.0, 0.0, 2.0]]))).all()


def test_rigid_motion(camera, flat, garment):
    shift = np.array([0.1, 0.05, 0.2], np.float32)
    moved = garment.vertices + shift
    (obs,) = camera.observe([moved], [garment.faces], N_POINTS, seed=0)  # same world: a refit
    near = np.linalg.norm(obs.points - moved[obs.vertex_ids], axis=1)
    assert near.max() <= garment.edge_length
    seen = obs.depth[obs.mask]
    assert np.all((seen > CONFIG.height - 0.2 - garment.layer_gap - 1e-5) & (seen < 1.3 + 1e-5))
    # a camera moved with the garment sees the same image, pixel for pixel
    c = CONFIG
    follow = TopDownCamera(
        CameraConfig(height=c.height + 0.2, target=(0.1, 0.05), resolution=c.resolution)
    )
    (same,) = follow.observe([moved], [garment.faces], N_POINTS, seed=0)
    assert (same.mask != flat.mask).sum() <= 3
    assert np.array_equal(same.visible, flat.visible)
    if np.array_equal(same.mask, flat.mask):  # then the same pixels are sampled
        np.testing.assert_allclose(same.points - shift, flat.points, atol=1e-4)
        assert np.mean(same.vertex_ids == flat.vertex_ids) > 0.99


def test_several_worlds_and_cache(camera, garment):
    other = make_garment("trousers", seed=2, resolution="tiny")
    worlds = [garment.vertices, other.vertices + np.float32([0.0, 0.0, 0.1])]
    obs = camera.observe(worlds, [garment.faces, other.faces], 100, seed=3)
    assert [len(o.visible) for o in obs] == [len(garment.vertices), len(other.vertices)]
    assert camera.observe(worlds, [garment.faces, other.faces], 100, seed=3)[1].points.tolist() == (
        obs[1].points.tolist()
    )
    # world 0 changes garment: its mesh is rebuilt from the new faces
    (swap,) = camera.observe([other.vertices], [other.faces], 100, seed=3)
    assert len(swap.visible) == len(other.vertices)
    assert np.abs(swap.points[:, 2] - 0.1).min() > 0.05  # not the other world's lifted copy


def test_sampling_noise_and_drop(garment):
    few = TopDownCamera(CameraConfig(height=1.5, resolution=16))
    (obs,) = few.observe([garment.vertices], [garment.faces], 500, seed=0)
    assert len(obs.points) == 500 and obs.mask.sum() < 500  # drawn with replacement

    noisy = TopDownCamera(
        CameraConfig(height=1.5, resolution=64, depth_noise_std=0.01, drop_fraction=0.25)
    )
    (obs,) = noisy.observe([garment.vertices], [garment.faces], 200, seed=1)
    assert len(obs.points) == 150
    uv = noisy.project(obs.points)
    rows, cols = np.floor(uv[:, 1]).astype(int), np.floor(uv[:, 0]).astype(int)
    np.testing.assert_allclose(obs.depth[rows, cols], 1.5 - obs.points[:, 2], atol=1e-4)
    assert 0.005 < np.std(obs.depth[obs.mask]) < 0.02


def test_config_and_input_errors(camera, garment):
    for kwargs, field in [
        ({"height": 0.0}, "height"),
        ({"fov_deg": 180.0}, "fov_deg"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": 64.0}, "resolution"),
        ({"target": (0.0,)}, "target"),
        ({"depth_noise_std": -0.1}, "depth_noise_std"),
        ({"drop_fraction": 1.0}, "drop_fraction"),
        ({"visibility_tolerance": float("nan")}, "visibility_tolerance"),
    ]:
        with pytest.raises(ValueError, match=field):
            CameraConfig(**kwargs)
    v, f = garment.vertices, garment.faces
    with pytest.raises(ValueError, match="one entry per world"):
        camera.observe([v], [f, f], 10, seed=0)
    with pytest.raises(ValueError, match=r"positions\[0\] has NaN"):
        camera.observe([np.full_like(v, np.nan)], [f], 10, seed=0)
    with pytest.raises(ValueError, match=r"faces\[0\] indices"):
        camera.observe([v[:10]], [f], 10, seed=0)
    with pytest.raises(ValueError, match="n_points"):
        camera.observe([v], [f], 0, seed=0)
    with pytest.raises(ValueError, match="pixels must have shape"):
        camera.pixel_to_ray(np.zeros((3, 3)))

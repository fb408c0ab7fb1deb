"""Task metrics: SoftGym coverage, mask IoU, keypoint distances, hang check, layer order,
input errors."""

from __future__ import annotations

import numpy as np
import pytest

from ugm.garments import make_garment
from ugm.sim.metrics import (
    HangResult,
    coverage,
    coverage_area,
    hang_check,
    keypoint_distances,
    layer_order,
    layer_pairs,
    mask_iou,
    self_intersections,
)


@pytest.fixture(scope="module")
def garment():
    return make_garment("tops", seed=0, resolution="tiny")


def softgym_area(pos: np.ndarray, radius: float, grid: int) -> float:
    """SoftGym's ``_get_current_covered_area`` (its loop variant), on (x, y) = pos[:, :2]."""
    low = pos[:, :2].min(0)
    span = (pos[:, :2].max(0) - low) / grid
    off = pos[:, :2] - low
    cells = np.zeros((grid, grid))
    for x, y in off:
        xl = max(int(np.round((x - radius) / span[0])), 0)
        xh = min(int(np.round((x + radius) / span[0])), grid)
        yl = max(int(np.round((y - radius) / span[1])), 0)
        yh = min(int(np.round((y + radius) / span[1])), grid)
        cells[xl:xh, yl:yh] = 1
    return cells.sum() * span[0] * span[1]


def test_coverage_area_matches_softgym_loop():
    rng = np.random.default_rng(0)
    for radius, grid in [(0.00625, 100), (0.03, 100), (0.05, 37)]:
        pos = rng.uniform(-0.3, 0.3, size=(300, 3))
        assert coverage_area(pos, radius=radius, grid=grid) == pytest.approx(
            softgym_area(pos, radius, grid), rel=1e-12
        )


def test_coverage_area_of_a_dense_square_is_its_area():
    xs = np.linspace(0.0, 0.5, 81)  # spacing 6.25 mm, SoftGym's particle radius
    x, y = np.meshgrid(xs, xs)
    pos = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    assert coverage_area(pos) == pytest.approx(0.25, rel=1e-6)


def test_coverage_flat_shrunk_translated(garment):
    """SoftGym's radius on the coarse tiny mesh: the surface samples make it measure cloth."""
    flat = garment.vertices.astype(np.float64)
    assert coverage(flat, garment) == 1.0
    shrunk = flat * np.array([0.5, 1.0, 1.0])
    assert 0.45 < coverage(shrunk, garment) < 0.6
    moved = flat + np.array([0.3, -0.2, 0.1])
    assert coverage(moved, garment) == pytest.approx(1.0, abs=2e-2)
    folded = flat.copy()  # the left half folded onto the right: about half the area
    left = folded[:, 0] > 0
    folded[left, 0] *= -1
    assert 0.45 < coverage(folded, garment) < 0.65


def test_coverage_degenerate_and_errors(garment):
    line = np.zeros((10, 3))
    line[:, 0] = np.linspace(0, 1, 10)
    assert coverage_area(line) == 0.0
    with pytest.raises(ValueError, match="positions must have shape"):
        coverage_area(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="positions has NaN"):
        coverage_area(np.full((4, 3), np.nan))
    with pytest.raises(ValueError, match="radius"):
        coverage_area(line, radius=-1.0)
    with pytest.raises(ValueError, match="grid"):
        coverage_area(line, grid=0)
    with pytest.raises(ValueError, match="garment's shape"):
        coverage(garment.vertices[:10], garment)


def test_mask_iou():
    a = np.zeros((4, 4), bool)
    b = np.zeros((4, 4), bool)
    assert mask_iou(a, b) == 1.0
    a[:2] = True
    assert mask_iou(a, a) == 1.0
    assert mask_iou(a, b) == 0.0
    b[1:3] = True
    assert mask_iou(a, b) == pytest.approx(4 / 12)
    with pytest.raises(ValueError, match="same shape"):
        mask_iou(a, np.zeros((4, 5), bool))
    with pytest.raises(ValueError, match="b must be a boolean mask"):
        mask_iou(a, b.astype(np.uint8))


def test_keypoint_distances(garment):
    k = garment.keypoints
    pos = garment.vertices.astype(np.float64)
    pairs = [("left_shoulder", "right_shoulder"), ("left_sleeve_end", "right_sleeve_end")]
    d = keypoint_distances(pos, garment, pairs)
    assert list(d) == ["left_shoulder-right_shoulder", "left_sleeve_end-right_sleeve_end"]
    expect = np.linalg.norm(pos[k["left_shoulder"]] - pos[k["right_shoulder"]])
    assert d["left_shoulder-right_shoulder"] == pytest.approx(expect)
    assert d["left_shoulder-right_shoulder"] > 0.1
    scaled = keypoint_distances(pos * 2.0, garment, pairs)
    for key in d:
        assert scaled[key] == pytest.approx(2.0 * d[key])
    with pytest.raises(KeyError, match=r"'collar'.*valid are.*left_shoulder"):
        keypoint_distances(pos, garment, [("left_shoulder", "collar")])
    with pytest.raises(ValueError, match="positions"):
        keypoint_distances(pos[:5], garment, pairs)


ROD = {"rod_start": np.array([-0.5, 0.0, 1.0]), "rod_end": np.array([0.5, 0.0, 1.0])}


def hanging_strip(bottom: float) -> np.ndarray:
    """A vertical strip of particles from just over the rod (z = 1.02) down to ``bottom``."""
    z = np.linspace(1.02, bottom, 30)
    return np.stack([np.zeros_like(z), np.full_like(z, 0.01), z], 1)


def test_hang_check_cases():
    ok = hang_check(hanging_strip(0.4), rod_radius=0.015, **ROD)
    assert isinstance(ok, HangResult)
    assert ok.success and ok.held_by_rod and not ok.touching_table
    assert ok.min_z == pytest.approx(0.4) and "hangs" in ok.reason

    long = hang_check(hanging_strip(0.005), rod_radius=0.015, **ROD)
    assert not long.success and long.touching_table and long.held_by_rod
    assert "table" in long.reason

    fallen = hanging_strip(0.4)
    fallen[:, 2] -= 0.9  # dropped below the rod, lowest point through the table
    res = hang_check(fallen, rod_radius=0.015, **ROD)
    assert not res.success and not res.held_by_rod and res.touching_table
    assert "not on the rod" in res.reason

    beside = hanging_strip(0.4) + np.array([0.6, 0.0, 0.0])  # past the rod's end
    res = hang_check(beside, rod_radius=0.015, **ROD)
    assert not res.held_by_rod and not res.success

    raised = hang_check(hanging_strip(0.4), rod_radius=0.015, table_z=0.5, **ROD)
    assert raised.touching_table and not raised.held_by_rod


def test_hang_check_errors():
    pos = hanging_strip(0.4)
    with pytest.raises(ValueError, match="rod_start"):
        hang_check(pos, rod_start=[0, 0], rod_end=[1, 0, 0], rod_radius=0.01)
    with pytest.raises(ValueError, match="rod_radius"):
        hang_check(pos, rod_radius=-0.01, **ROD)
    with pytest.raises(ValueError, match="hold_tol"):
        hang_check(pos, rod_radius=0.01, hold_tol=np.nan, **ROD)
    pos[3, 1] = np.nan
    with pytest.raises(ValueError, match="positions has NaN"):
        hang_check(pos, rod_radius=0.01, **ROD)


def test_layer_order_sees_a_layer_pushed_through_the_other(garment):
    vertex, _, bary = layer_pairs(garment)
    assert len(vertex) > 100 and np.all((bary >= 0) & (bary <= 1 + 1e-9))
    front = garment.layer[vertex] == 1
    assert 0 < front.sum() < len(vertex), "pairs from both layers"
    flat = layer_order(garment, garment.vertices)
    assert flat.crossed == 0 and flat.pairs == flat.total == len(vertex)
    # the same order in any pose: turned upside down and moved, nothing crossed
    upside_down = garment.vertices * [1, -1, -1] + [0.3, 0.0, 0.5]
    assert layer_order(garment, upside_down).crossed == 0
    # one patch of the front layer pushed 3 mm through the back layer: those pairs cross
    q = garment.vertices.copy()
    patch = (garment.layer == 1) & (
        np.linalg.norm(q[:, :2] - q[vertex[front][0], :2], axis=1) < 0.08
    )
    q[patch, 2] = -0.003
    pushed = layer_order(garment, q)
    assert 0 < pushed.crossed < pushed.pairs
    assert layer_order(garment, q, exclude=patch).crossed < pushed.crossed
    # both layers swapped: every pair crossed
    swapped = garment.vertices.copy()
    swapped[:, 2] = garment.layer_gap - swapped[:, 2]
    res = layer_order(garment, swapped)
    assert res.crossed == res.pairs == len(vertex)
    # pairs that moved apart are not checked
    apart = garment.vertices.copy()
    apart[garment.layer == 1, 2] += 0.05
    assert layer_order(garment, apart).pairs == 0


def test_self_intersections_count_cloth_through_cloth(garment):
    assert self_intersections(garment, garment.vertices) == 0
    upside_down = garment.vertices * [1, -1, -1] + [0.3, 0.0, 0.5]
    assert self_intersections(garment, upside_down) == 0
    # a patch of the front layer pushed 3 mm through the back layer: the edges that leave
    # the patch pierce the back layer's triangles, which are far away in the mesh
    q = garment.vertices.copy()
    centre = np.flatnonzero(garment.layer == 1)[0]
    patch = (garment.layer == 1) & (np.linalg.norm(q[:, :2] - q[centre, :2], axis=1) < 0.08)
    q[patch, 2] = -0.003
    assert self_intersections(garment, q) > 0


def test_layer_order_errors(garment):
    with pytest.raises(ValueError, match="positions must have"):
        layer_order(garment, garment.vertices[:-1])
    with pytest.raises(ValueError, match="max_distance"):
        layer_order(garment, garment.vertices, max_distance=0.0)
    with pytest.raises(ValueError, match="exclude"):
        layer_order(garment, garment.vertices, exclude=np.zeros(3, dtype=bool))

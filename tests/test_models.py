"""The correspondence network (ugm.models) and its losses (ugm.learn.losses)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from ugm.conf import CONF_DIR
from ugm.learn import cloud_info_nce, info_nce, weighted_info_nce
from ugm.models import (
    MirrorEnsemble,
    PointNet2,
    ball_query,
    farthest_point_sample,
    interpolate_features,
    match_features,
    mirrored_left_right,
    normalize_cloud,
    three_nn,
    triton_available,
)

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"centres": (128, 64, 16, 8), "radii": (0.05, 0.1, 0.2, 0.4), "neighbours": 16}
SMALL_UNIT = {**SMALL, "radii": (0.2, 0.4, 0.8, 1.6), "frame": "unit"}
CUDA = torch.cuda.is_available() and triton_available()


def _cloud(batch: int, count: int, seed: int = 0) -> torch.Tensor:
    """(B, N, 3) float32 points on a wavy 0.6 m sheet, m."""
    g = torch.Generator().manual_seed(seed)
    uv = (torch.rand(batch, count, 2, generator=g) - 0.5) * 0.6
    z = 0.05 * torch.sin(8 * uv[..., :1]) * torch.cos(5 * uv[..., 1:])
    return torch.cat([uv, z], dim=-1) + 0.001 * torch.randn(batch, count, 3, generator=g)


# --- brute-force references (numpy, float64, one point at a time) ---------------------------


def _fps_reference(points: np.ndarray, n: int) -> list[int]:
    chosen, nearest = [0], np.full(len(points), np.inf)
    for _ in range(1, n):
        last = points[chosen[-1]]
        for j, p in enumerate(points):
            nearest[j] = min(nearest[j], float(((p - last) ** 2).sum()))
        chosen.append(int(np.argmax(nearest)))  # first maximum
    return chosen


def _ball_query_reference(points: np.ndarray, centre: np.ndarray, radius: float, k: int):
    found = [j for j, p in enumerate(points) if ((p - centre) ** 2).sum() < radius**2][:k]
    if not found:
        return [0] * k
    return found + [found[0]] * (k - len(found))


# --- sampling and grouping ---------------------------------------------------------------------


def test_farthest_point_sample_matches_brute_force():
    points = _cloud(2, 300)
    index = farthest_point_sample(points, 40)
    assert index.shape == (2, 40) and index.dtype == torch.int64
    for b in range(2):
        assert index[b].tolist() == _fps_reference(points[b].double().numpy(), 40)


def test_farthest_point_sample_duplicates_and_all_points():
    points = _cloud(1, 30)
    points[0, 10:20] = points[0, :10]  # 10 points appear twice
    index = farthest_point_sample(points, 30)  # more than the 20 distinct points
    assert index[0].tolist() == _fps_reference(points[0].double().numpy(), 30)
    assert len(set(index[0, :20].tolist())) == 20  # every distinct point before any repeat
    assert farthest_point_sample(points, 1).tolist() == [[0]]


@pytest.mark.parametrize(("radius", "k"), [(0.05, 8), (0.15, 16), (10.0, 40), (0.002, 4)])
def test_ball_query_matches_brute_force(radius, k):
    points = _cloud(2, 200, seed=1)
    centres = torch.cat([points[:, ::25], torch.full((2, 1, 3), 5.0)], dim=1)  # + a far centre
    index = ball_query(points, centres, radius, k)
    assert index.shape == (2, centres.shape[1], k) and index.dtype == torch.int64
    for b in range(2):
        for s in range(centres.shape[1]):
            expected = _ball_query_reference(points[b].numpy(), centres[b, s].numpy(), radius, k)
            assert index[b, s].tolist() == expected, (b, s)


def test_ball_query_pads_with_first_and_keeps_duplicates():
    points = torch.tensor([[[0, 0, 0], [5, 0, 0], [0.1, 0, 0], [0.1, 0, 0], [9, 9, 9]]]).float()
    centres = torch.tensor([[[0.0, 0, 0], [5, 0, 0], [-7, 0, 0]]])
    index = ball_query(points, centres, 0.5, 4)
    assert index.tolist() == [[[0, 2, 3, 0], [1, 1, 1, 1], [0, 0, 0, 0]]]
    assert ball_query(points, centres, 100.0, 7)[0, 0].tolist() == [0, 1, 2, 3, 4, 0, 0]


def test_sampling_rejects_bad_input():
    points = _cloud(1, 50)
    with pytest.raises(ValueError, match=r"n must be an int in \[1, N=50\]"):
        farthest_point_sample(points, 51)
    with pytest.raises(ValueError, match=r"points must have shape \(B, N, 3\)"):
        farthest_point_sample(points[0], 5)
    with pytest.raises(ValueError, match="radius must be > 0"):
        ball_query(points, points[:, :3], 0.0, 4)
    with pytest.raises(ValueError, match="share batch size"):
        ball_query(points, torch.zeros(2, 3, 3), 0.1, 4)
    with pytest.raises(ValueError, match="backend must be one of"):
        farthest_point_sample(points, 5, backend="cuda")
    if not CUDA:
        with pytest.raises(ValueError, match="needs a CUDA tensor"):
            farthest_point_sample(points, 5, backend="triton")


def test_three_nn_and_interpolation():
    query, reference = _cloud(2, 500, seed=2), _cloud(2, 40, seed=3)
    distances, index = three_nn(query, reference)
    brute = torch.cdist(query.double(), reference.double())  # (B, n, m)
    expected = brute.topk(3, dim=-1, largest=False)
    assert torch.equal(index, expected.indices)
    torch.testing.assert_close(distances.double(), expected.values, rtol=1e-5, atol=1e-6)

    features = torch.randn(2, 40, 5, requires_grad=True)
    mixed = interpolate_features(query, reference, features)  # (B, n, 5)
    weights = 1 / (distances + 1e-8)
    weights = weights / weights.sum(-1, keepdim=True)
    by_hand = (features[torch.arange(2)[:, None, None], index] * weights[..., None]).sum(2)
    torch.testing.assert_close(mixed, by_hand)
    at_reference = interpolate_features(reference, reference, features)  # the points themselves
    torch.testing.assert_close(at_reference, features, rtol=1e-4, atol=1e-4)
    mixed.sum().backward()
    assert torch.isfinite(features.grad).all()


# --- normalisation and the network ------------------------------------------------------------


def test_normalize_cloud_maps_to_unit_ball():
    points = _cloud(3, 100) * torch.tensor([1.0, 2.0, 0.5]) + torch.tensor([0.3, -2.0, 0.8])
    normalized, centre, scale = normalize_cloud(points)
    assert centre.shape == (3, 1, 3) and scale.shape == (3, 1, 1)
    torch.testing.assert_close(normalized.mean(1), torch.zeros(3, 3), atol=1e-6, rtol=0)
    torch.testing.assert_close(normalized.norm(dim=-1).amax(1), torch.ones(3))
    torch.testing.assert_close(normalized * scale + centre, points)
    single, centre, scale = normalize_cloud(points[0])
    assert single.shape == (100, 3) and centre.shape == (1, 3) and scale.shape == (1, 1)
    torch.testing.assert_close(single, normalized[0])


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (torch.zeros(4, 2), r"shape \(N, 3\) or \(B, N, 3\)"),
        (torch.zeros(1, 0, 3), "empty cloud"),
        (torch.tensor([[0.0, 0, 0], [1, float("nan"), 0]]), "NaN or inf"),
        (torch.tensor([[0.0, 0, 0], [float("inf"), 0, 0]]), "NaN or inf"),
        (torch.ones(5, 3), "all coincide"),
    ],
)
def test_normalize_cloud_rejects_bad_clouds(points, message):
    with pytest.raises(ValueError, match=message):
        normalize_cloud(points)


def test_pointnet2_features_are_unit_length_and_trainable():
    torch.manual_seed(0)
    model = PointNet2(**SMALL, feature_dim=32)
    features = model(_cloud(2, 300))
    assert features.shape == (2, 300, 32) and features.dtype == torch.float32
    torch.testing.assert_close(features.norm(dim=-1), torch.ones(2, 300))
    features[:, :10].sum().backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)


def test_pointnet2_default_shape_and_autocast():
    model = PointNet2()  # the reference layout: 1024/256/64/16 centres, 512-d features
    assert model.min_points == 1024
    assert sum(p.numel() for p in model.parameters()) > 1_000_000
    with torch.autocast("cpu", dtype=torch.bfloat16):
        features = model(_cloud(1, 1100))
    assert features.shape == (1, 1100, 512) and features.dtype == torch.float32
    torch.testing.assert_close(features.norm(dim=-1), torch.ones(1, 1100))
    features[0, :5].sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())


def test_width_multiplies_every_mlp_and_checkpoints_keep_it(tmp_path):
    """model.width=2 doubles each set-abstraction and propagation layer (the head stays), and a
    checkpoint of it loads as the wide network."""
    from ugm.learn import Descriptor

    narrow, wide = PointNet2(**SMALL), PointNet2(**SMALL, width=2)
    for a, b in zip(narrow.set_abstractions, wide.set_abstractions, strict=True):
        assert b.mlp[-3].out_features == 2 * a.mlp[-3].out_features
    for a, b in zip(narrow.feature_propagations, wide.feature_propagations, strict=True):
        assert b.mlp[-3].out_features == 2 * a.mlp[-3].out_features
    assert wide.head[-1].out_features == narrow.head[-1].out_features
    assert sum(p.numel() for p in wide.parameters()) > 2 * sum(
        p.numel() for p in narrow.parameters()
    )
    hparams = {"model": {**SMALL, "width": 2, "frame": "metric"}, "category": "tops"}
    state = {f"model.{k}": v for k, v in wide.state_dict().items()}
    torch.save({"hyper_parameters": hparams, "state_dict": state}, tmp_path / "wide.ckpt")
    assert Descriptor.load(tmp_path / "wide.ckpt").model.width == 2
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="width must be an int >= 1"):
            PointNet2(**SMALL, width=bad)


def test_unit_frame_is_invariant_to_translation_and_scale():
    torch.manual_seed(1)
    model = PointNet2(**SMALL_UNIT).eval()
    points = _cloud(1, 400, seed=4)
    moved = points * 1.7 + torch.tensor([0.4, -1.3, 0.25])  # a bigger garment elsewhere
    with torch.no_grad():
        torch.testing.assert_close(model(moved), model(points), rtol=0, atol=1e-4)


def test_metric_frame_sees_size_and_position_but_not_placement():
    torch.manual_seed(1)
    model = PointNet2(**SMALL).eval()
    assert model.frame == "metric"
    points = _cloud(1, 400, seed=4)
    with torch.no_grad():
        features = model(points)
        shifted = model(points + torch.tensor([0.4, -1.3, 0.25]))  # the same cloth elsewhere
        bigger = model(points * 1.3)  # a bigger garment: metric scale is information
    torch.testing.assert_close(shifted, features, rtol=0, atol=1e-4)
    assert (bigger - features).abs().max() > 1e-5  # the unit frame: ~2e-8 (float rounding)
    xyz, position = model.input_frame(points)
    torch.testing.assert_close(xyz.mean(dim=1), torch.zeros(1, 3), rtol=0, atol=1e-6)
    assert position is xyz  # the centred coordinates are the input points' features
    assert model.set_abstractions[0].mlp[0].in_features == 6  # offsets + position


def test_mirror_ensemble_puts_the_mirrors_features_beside_the_clouds():
    """Twice the length, unit length, cosines the mean of the two networks' cosines, and the
    ensemble of the mirrored cloud is the ensemble with its halves swapped (a mirror about the
    cloud's own centroid, left to right: x only)."""
    torch.manual_seed(2)
    model = PointNet2(**SMALL, feature_dim=16).eval()
    ensemble = MirrorEnsemble(model)
    points = _cloud(2, 300, seed=5) + torch.tensor([0.3, -0.2, 0.0])
    mirrored = points.clone()
    mirrored[..., 0] = 2 * points[..., 0].mean(dim=1, keepdim=True) - points[..., 0]
    with torch.no_grad():
        both, of_mirror = ensemble(points), ensemble(mirrored)  # (2, 300, 32) each
        plain, plain_mirrored = model(points), model(mirrored)  # (2, 300, 16) each
    assert both.shape == (2, 300, 32)
    torch.testing.assert_close(both.norm(dim=-1), torch.ones(2, 300), rtol=0, atol=1e-5)
    cosine = both[0] @ both[1].T  # (300, 300)
    mean = (plain[0] @ plain[1].T + plain_mirrored[0] @ plain_mirrored[1].T) / 2
    torch.testing.assert_close(cosine, mean, rtol=0, atol=1e-5)
    swapped = torch.cat([both[..., 16:], both[..., :16]], dim=-1)
    torch.testing.assert_close(of_mirror, swapped, rtol=0, atol=1e-4)
    assert (of_mirror - both).abs().max() > 1e-3  # the mirror is another cloud to the network


def test_mirrored_left_right_is_one_rule_for_arrays_and_tensors():
    """x reflected about each cloud's own mean x, y and z kept; numpy and torch agree, and a
    second mirror gives the cloud back (the pairs' augmentation and the ensemble share it)."""
    points = _cloud(2, 50, seed=3) + torch.tensor([0.4, 0.1, 0.0])  # (2, 50, 3)
    of_tensor = mirrored_left_right(points)
    of_array = mirrored_left_right(points.numpy())
    assert isinstance(of_array, np.ndarray) and of_array.dtype == np.float32
    np.testing.assert_allclose(of_array, of_tensor.numpy(), atol=1e-6)
    torch.testing.assert_close(of_tensor[..., 1:], points[..., 1:], rtol=0, atol=0)
    torch.testing.assert_close(of_tensor[..., 0].mean(-1), points[..., 0].mean(-1))
    assert (of_tensor[..., 0] - points[..., 0]).abs().max() > 0.1
    torch.testing.assert_close(mirrored_left_right(of_tensor), points, rtol=0, atol=1e-6)


def test_old_unit_frame_checkpoints_load(tmp_path):
    """A checkpoint from before the metric frame (its hparams name no frame) loads as "unit"."""
    from ugm.learn import Descriptor

    model = PointNet2(**SMALL_UNIT)
    hparams = {"model": {k: v for k, v in SMALL_UNIT.items() if k != "frame"}, "category": "tops"}
    state = {f"model.{k}": v for k, v in model.state_dict().items()}
    torch.save({"hyper_parameters": hparams, "state_dict": state}, tmp_path / "old.ckpt")
    loaded = Descriptor.load(tmp_path / "old.ckpt")
    assert loaded.model.frame == "unit"
    points = _cloud(1, 300)[0]
    with torch.no_grad():
        expected = model.eval()(points[None])[0].numpy()
    np.testing.assert_allclose(loaded.features(points), expected, atol=1e-5)


def test_pointnet2_rejects_bad_input():
    model = PointNet2(**SMALL)
    with pytest.raises(ValueError, match=r"must be a \(B, N, 3\) tensor"):
        model(torch.zeros(200, 3))
    with pytest.raises(ValueError, match=r"N=100 points per cloud; PointNet2 needs at least 128"):
        model(_cloud(1, 100))
    bad = _cloud(1, 200)
    bad[0, 7, 1] = float("nan")
    with pytest.raises(ValueError, match="NaN or inf"):
        model(bad)
    with pytest.raises(ValueError, match="decrease strictly"):
        PointNet2(centres=(64, 128, 16, 8))
    with pytest.raises(ValueError, match="4 values each"):
        PointNet2(radii=(0.1, 0.2))
    with pytest.raises(ValueError, match="radii must be > 0"):
        PointNet2(radii=(0.1, 0.2, 0.0, 0.8))
    with pytest.raises(ValueError, match="at most the previous level's centres"):
        PointNet2(centres=(128, 64, 16, 8), neighbours=32)
    with pytest.raises(ValueError, match="frame must be one of"):
        PointNet2(frame="normalised")


def test_model_config_builds_the_network():
    cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "model" / "pointnet2.yaml"))
    model = PointNet2(**cfg)  # every key is a PointNet2 argument (the learner passes them all)
    assert model.centres == (1024, 256, 64, 16) and model.feature_dim == 512


def test_match_features_picks_most_similar_point():
    cloud = torch.nn.functional.normalize(torch.randn(50, 8, generator=torch.Generator()), dim=-1)
    query = cloud[[7, 31, 7]] + 0.01
    index, similarity = match_features(query, cloud)
    assert index.tolist() == [7, 31, 7] and similarity.shape == (3,)
    batched, _ = match_features(query[None], cloud[None])
    assert batched.tolist() == [[7, 31, 7]]
    with pytest.raises(ValueError, match="feature lengths differ"):
        match_features(query[:, :4], cloud)


# --- losses ----------------------------------------------------------------------------------


def _loss_example():
    query = torch.tensor([[1.0, 0.0], [0.0, 1.0]], requires_grad=True)
    positive = torch.tensor([[0.6, 0.8], [0.0, 1.0]])
    negatives = torch.tensor([[[0.0, 1.0], [-1.0, 0.0]], [[1.0, 0.0], [0.8, 0.6]]])
    return query, positive, negatives


def test_info_nce_by_hand():
    query, positive, negatives = _loss_example()
    # query 0, tau 0.5: positive 0.6 / 0.5 = 1.2; negatives 0 and -2
    first = -math.log(math.exp(1.2) / (math.exp(1.2) + math.exp(0.0) + math.exp(-2.0)))
    # query 1: positive 1 / 0.5 = 2; negatives 0 and 1.2
    second = -math.log(math.exp(2.0) / (math.exp(2.0) + math.exp(0.0) + math.exp(1.2)))
    per_query = info_nce(query, positive, negatives, temperature=0.5, reduction="none")
    torch.testing.assert_close(per_query, torch.tensor([first, second]))
    loss = info_nce(query, positive, negatives, temperature=0.5)
    assert loss.shape == () and math.isclose(loss.item(), (first + second) / 2, rel_tol=1e-6)
    loss.backward()
    assert torch.isfinite(query.grad).all() and query.grad.abs().sum() > 0


def test_weighted_info_nce_by_hand():
    query, positive, negatives = _loss_example()
    weights = torch.tensor([[2.0, 0.5], [0.0, 3.0]])
    first = -math.log(math.exp(1.2) / (math.exp(1.2) + 2.0 * math.exp(0.0) + 0.5 * math.exp(-2.0)))
    second = -math.log(math.exp(2.0) / (math.exp(2.0) + 0.0 + 3.0 * math.exp(1.2)))
    loss = weighted_info_nce(query, positive, negatives, weights, temperature=0.5, reduction="none")
    torch.testing.assert_close(loss, torch.tensor([first, second]))
    loss.sum().backward()  # a zero weight gives no NaN gradient
    assert torch.isfinite(query.grad).all()
    ones = weighted_info_nce(query, positive, negatives, torch.ones(2, 2), temperature=0.5)
    torch.testing.assert_close(ones, info_nce(query, positive, negatives, temperature=0.5))


def test_cloud_info_nce_is_info_nce_over_every_kept_point():
    g = torch.Generator().manual_seed(3)
    query = torch.nn.functional.normalize(torch.randn(2, 4, 8, generator=g), dim=-1)
    cloud = torch.nn.functional.normalize(torch.randn(2, 30, 8, generator=g), dim=-1)
    positive = torch.randint(30, (2, 4), generator=g)
    excluded = torch.rand(2, 4, 30, generator=g) < 0.3
    excluded.scatter_(2, positive[..., None], True)  # asked to drop the target: it stays
    valid = torch.tensor([[True, True, False, True], [True, False, True, True]])
    loss = cloud_info_nce(query, cloud, positive, excluded, valid, temperature=0.1)
    expected = []
    for b, p in valid.nonzero().tolist():
        others = [n for n in range(30) if n != positive[b, p] and not excluded[b, p, n]]
        expected.append(
            info_nce(query[b, p][None], cloud[b, positive[b, p]][None], cloud[b, others][None])
        )
    torch.testing.assert_close(loss, torch.stack(expected).mean())
    with pytest.raises(ValueError, match="no valid query"):
        cloud_info_nce(query, cloud, positive, excluded, torch.zeros_like(valid))


def test_info_nce_is_stable_at_tiny_temperature():
    query = torch.tensor([[1.0, 0.0], [1.0, 0.0]])
    positive = torch.tensor([[1.0, 0.0], [0.6, 0.8]])
    negatives = torch.tensor([[[0.0, 1.0], [-1.0, 0.0]], [[0.6, -0.8], [0.0, 1.0]]])
    # logits up to 1,000: exp overflows float32, logsumexp does not
    loss = info_nce(query, positive, negatives, temperature=1e-3, reduction="none")
    assert torch.isfinite(loss).all()
    assert math.isclose(loss[0].item(), 0.0, abs_tol=1e-6)  # positive far ahead: loss ~ 0
    # tied with a negative; logits near 600 leave float32 ~1e-4 of resolution
    assert math.isclose(loss[1].item(), math.log(2), abs_tol=2e-4)


def test_losses_reject_bad_input():
    query, positive, negatives = _loss_example()
    with pytest.raises(ValueError, match="shapes disagree"):
        info_nce(query, positive[:1], negatives)
    with pytest.raises(ValueError, match="negative_features must be a 3-d tensor"):
        info_nce(query, positive, negatives[:, 0])
    with pytest.raises(ValueError, match="temperature must be > 0"):
        info_nce(query, positive, negatives, temperature=0.0)
    with pytest.raises(ValueError, match="reduction must be one of"):
        info_nce(query, positive, negatives, reduction="sum")
    with pytest.raises(ValueError, match="finite and >= 0"):
        weighted_info_nce(query, positive, negatives, torch.tensor([[1.0, -1.0], [1.0, 1.0]]))
    with pytest.raises(ValueError, match=r"\(P, M\) = \(2, 2\)"):
        weighted_info_nce(query, positive, negatives, torch.ones(2, 3))


# --- the benchmark and the GPU paths ---------------------------------------------------------


def test_bench_runs_on_cpu(tmp_path):
    from ugm.models.bench import main

    out = tmp_path / "bench.json"
    main(
        ["--device", "cpu", "--pairs", "1", "--points", "1024", "--steps", "1"]
        + ["--positives", "4", "--negatives", "8", "--query-points", "1024", "--json", str(out)]
    )
    result = OmegaConf.to_container(OmegaConf.load(out))  # JSON is YAML
    assert result["clouds"] == 2 and result["sampling_backend"] == "torch"
    assert result["it_per_s"] > 0 and result["query_ms"] > 0 and math.isfinite(result["final_loss"])


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU and triton")
def test_triton_kernels_match_torch_fallback():
    points = _cloud(4, 10_000, seed=5).cuda()
    points[1, 5000:5100] = points[1, :100]  # duplicates
    xyz, _, _ = normalize_cloud(points)
    fast = farthest_point_sample(xyz, 1024, backend="triton")
    slow = farthest_point_sample(xyz, 1024, backend="torch")
    assert torch.equal(fast, slow)
    centres = xyz[torch.arange(4, device="cuda")[:, None], fast]
    centres = torch.cat([centres, torch.full((4, 1, 3), 9.0, device="cuda")], dim=1)
    for radius, k in [(0.15, 32), (0.02, 32), (0.6, 64), (3.0, 5)]:
        assert torch.equal(
            ball_query(xyz, centres, radius, k, backend="triton"),
            ball_query(xyz, centres, radius, k, backend="torch"),
        ), (radius, k)


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU and triton")
def test_pointnet2_trains_on_gpu_in_bfloat16():
    model = PointNet2().cuda()
    with torch.autocast("cuda", dtype=torch.bfloat16):
        features = model(_cloud(4, 10_000).cuda())
    assert features.shape == (4, 10_000, 512) and features.dtype == torch.float32
    torch.testing.assert_close(features.norm(dim=-1), torch.ones(4, 10_000, device="cuda"))
    features[:, :100].sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())


_INTERPRETER_CHECK = """
import torch
from ugm.models._src import sampling, triton_sampling
g = torch.Generator().manual_seed(0)
points = torch.rand(2, 700, 3, generator=g)
points[1, 300:320] = points[1, :20]
fps = triton_sampling.farthest_point_sample_triton(points, 64)
assert torch.equal(fps, sampling._farthest_point_sample_torch(points, 64)), "fps"
centres = torch.cat([points[:, :50], torch.full((2, 1, 3), 9.0)], 1).contiguous()
for radius, k in [(0.1, 16), (0.3, 32), (5.0, 40)]:
    fast = triton_sampling.ball_query_triton(points, centres, radius, k)
    assert torch.equal(fast, sampling._ball_query_torch(points, centres, radius, k)), radius
"""


@pytest.mark.slow
@pytest.mark.skipif(not triton_available(), reason="needs triton (its interpreter runs on a CPU)")
def test_triton_kernels_in_interpreter():
    env = {**os.environ, "TRITON_INTERPRET": "1"}
    subprocess.run([sys.executable, "-c", _INTERPRETER_CHECK], check=True, env=env, cwd=ROOT)

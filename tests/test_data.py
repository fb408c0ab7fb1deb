"""Self-play shards and training pairs, on data the simulator made (the session's smoke run)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from ugm.data import Shard, prepare_data
from ugm.data.datamodule import SelfPlayDataModule
from ugm.data.pairs import (
    DEFORM,
    DENSE_TEMPLATE_TOLERANCE,
    OBJECT,
    PairConfig,
    PairDataset,
    far_negatives,
    make_pair,
    view,
)


def test_shards_hold_every_state(smoke_shards, smoke_run):
    _, cfg, _, _ = smoke_run
    held_out = cfg.data.selfplay.held_out_states
    assert held_out != cfg.data.selfplay.states  # the smoke run has its own held-out count
    for split in ("val", "test"):
        assert {s.num_states for s in smoke_shards.load(split)} == {held_out + 1}
    for shard in smoke_shards.load("train"):
        S = cfg.data.selfplay.states + 1
        assert shard.num_states == S and shard.action_kinds[0] == "flat"
        assert shard.points.shape == (S, cfg.data.selfplay.points, 3)
        assert np.all(np.isnan(shard.actions[0])) and np.all(np.isfinite(shard.actions[1:]))
        # the flat state is the garment itself; later states moved
        lift = cfg.sim.cloth.particle_radius  # the simulator rests cloth on its particle radius
        np.testing.assert_allclose(shard.flat_points(0) + [0, 0, lift], shard.points[0], atol=2e-3)
        assert np.abs(shard.positions[1] - shard.positions[0]).max() > 0.05
        # barycentrics put every observed point on its triangle in that state
        rebuilt = shard.interpolate(shard.positions[1], 1)
        assert np.abs(rebuilt - shard.points[1]).max() < 1e-3


def test_shard_errors(tmp_path, smoke_shards):
    with pytest.raises(FileNotFoundError, match=r"missing\.npz"):
        Shard.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a self-play shard"):
        Shard.load(tmp_path / "other.npz")
    shard = smoke_shards.load("train")[0]
    with pytest.raises(ValueError, match="'visible'"):
        Shard(**{**shard.__dict__, "visible": shard.visible[:, :-1]})


def test_positives_are_visible_true_correspondences(smoke_shards):
    shards = smoke_shards.load("train")
    config = PairConfig(points=1024, positives=16, negatives=8)
    rng = np.random.default_rng(0)
    shard = shards[0]
    a, b = view(shard, 0, 1024, rng), view(shard, 1, 1024, rng)
    pair = make_pair(a, b, DEFORM, config, rng)
    assert pair["positive_valid"].all()
    ia, ib = pair["positive_a"], pair["positive_b"]
    gap = np.linalg.norm(a.flat[ia] - b.flat[ib], axis=1)
    assert gap.max() < config.match_tolerance  # the same place on the flat garment
    assert shard.visible[1][a.vertex_ids[ia]].all()  # seen in both views
    assert pair["negative_b"].shape == (16, 8) and pair["negative_b"].max() < 1024

    other = shards[1]
    c = view(other, 1, 1024, rng)
    pair = make_pair(a, c, OBJECT, config, rng)
    ia, ib = pair["positive_a"][pair["positive_valid"]], pair["positive_b"][pair["positive_valid"]]
    assert len(ia)
    skeleton_a = list(shard.garment.skeleton)
    k = [skeleton_a.index(v) for v in a.vertex_ids[ia]]  # which skeleton point each one is
    assert np.array_equal(other.garment.skeleton[k], c.vertex_ids[ib])  # point k on both
    assert shard.visible[0][a.vertex_ids[ia]].all() and other.visible[1][c.vertex_ids[ib]].all()


def test_dense_object_positives_match_template_places_in_training_only(smoke_shards):
    shards = smoke_shards.load("train")
    config = PairConfig(points=1024, positives=64, negatives=8, object_positives="dense")
    rng = np.random.default_rng(1)
    a, c = view(shards[0], 0, 1024, rng), view(shards[1], 1, 1024, rng)
    dense = make_pair(a, c, OBJECT, config, rng, dense=True)
    skeleton = make_pair(a, c, OBJECT, config, rng)
    assert dense["positive_valid"].all()
    ia, ib = dense["positive_a"], dense["positive_b"]
    gap = np.linalg.norm(a.template[ia] - c.template[ib], axis=1)
    assert gap.max() < DENSE_TEMPLATE_TOLERANCE  # the same template place, hence the same layer
    assert np.array_equal(np.sign(a.template[ia, 2]), np.sign(c.template[ib, 2]))
    # far more distinct places than the skeleton's (at most its 48 points)
    distinct = len(np.unique(ia))
    assert distinct > 2 * len(np.unique(skeleton["positive_a"][skeleton["positive_valid"]]))
    # training pairs draw dense positives; validation and test pairs keep the skeleton
    drawn = PairDataset(shards, config, length=8, kinds=("object",))
    fixed = PairDataset(shards, config, length=8, kinds=("object",), fixed=True)
    plain = PairDataset(shards, PairConfig(points=1024, positives=64, negatives=8),
                        length=8, kinds=("object",), fixed=True)  # fmt: skip
    places = {"drawn": 0, "fixed": 0}  # distinct positives over 4 pairs of each
    for i in range(4):
        assert np.array_equal(fixed[i]["positive_a"], plain[i]["positive_a"])
        item = drawn[i]
        a_template = item["template_a"][item["positive_a"]]
        b_template = item["template_b"][item["positive_b"]]
        assert np.linalg.norm(a_template - b_template, axis=1).max() < DENSE_TEMPLATE_TOLERANCE
        places["drawn"] += len(np.unique(item["positive_a"]))
        places["fixed"] += len(np.unique(fixed[i]["positive_a"][fixed[i]["positive_valid"]]))
    assert places["drawn"] > 1.5 * places["fixed"]
    with pytest.raises(ValueError, match="object_positives"):
        PairConfig(object_positives="skeletons")


def test_negatives_lie_far_from_their_positive(smoke_shards):
    shards = smoke_shards.load("train")
    config = PairConfig(points=1024, positives=16, negatives=64, negative_radius=0.05)
    rng = np.random.default_rng(2)
    for kind, (sa, sb) in ((DEFORM, (0, 0)), (OBJECT, (0, 1))):
        a, b = view(shards[sa], 0, 1024, rng), view(shards[sb], 1, 1024, rng)
        pair = make_pair(a, b, kind, config, rng)
        positive = b.flat[pair["positive_b"]]  # (P, 3)
        negative = b.flat[pair["negative_b"]]  # (P, M, 3)
        gap = np.linalg.norm(negative - positive[:, None], axis=-1)
        assert gap.min() > config.negative_radius, kind
        assert not (pair["negative_b"] == pair["positive_b"][:, None]).any()
    with pytest.raises(ValueError, match="negative_radius"):
        PairConfig(negative_radius=-0.01)


def test_far_negatives_are_uniform_over_the_far_points():
    rng = np.random.default_rng(0)
    flat = np.stack([np.linspace(0.0, 1.0, 101), np.zeros(101), np.zeros(101)], axis=1)
    positive = np.array([0, 50, 100])
    drawn = far_negatives(flat, positive, 20_000, 0.3, rng)  # (3, 20000)
    for row, p in zip(drawn, positive, strict=True):
        allowed = np.flatnonzero(np.abs(flat[:, 0] - flat[p, 0]) > 0.3)
        assert np.isin(row, allowed).all()
        counts = np.bincount(row, minlength=101)[allowed]
        assert counts.min() > 0.7 * counts.mean() and counts.max() < 1.3 * counts.mean()
    # nearly every point close: the exact fallback; none far at all: any point but the positive
    few = far_negatives(flat, np.array([50]), 50, 0.49, rng)
    assert np.isin(few, [0, 100]).all()
    none = far_negatives(flat, np.array([50]), 50, 5.0, rng)
    assert (none != 50).all()


def test_yaw_augment_turns_training_clouds_only(smoke_shards):
    shards = smoke_shards.load("train")
    plain, turned = (
        PairDataset(
            shards,
            PairConfig(points=256, positives=4, yaw_augment=yaw, mirror_augment=False),
            length=2,
        )
        for yaw in (0.0, 180.0)
    )
    a, b = plain[0], turned[0]  # the same draws; only the turn differs
    for key in ("points_a", "points_b"):
        assert np.abs(a[key] - b[key]).max() > 0.01
        np.testing.assert_allclose(a[key][:, 2], b[key][:, 2], atol=1e-6)  # about the vertical
        np.testing.assert_allclose(a[key].mean(0), b[key].mean(0), atol=1e-5)
        radius = [np.linalg.norm(c[key] - c[key].mean(0), axis=1) for c in (a, b)]
        np.testing.assert_allclose(*radius, atol=1e-5)
    assert all(np.array_equal(a[k], b[k]) for k in a if k not in ("points_a", "points_b"))
    config = PairConfig(points=256, positives=4, yaw_augment=180.0)
    fixed = PairDataset(shards, config, length=2, fixed=True)[1]
    fixed_plain = PairDataset(shards, PairConfig(points=256, positives=4), length=2, fixed=True)[1]
    assert np.array_equal(fixed["points_a"], fixed_plain["points_a"])  # validation: never turned
    with pytest.raises(ValueError, match="yaw_augment"):
        PairConfig(yaw_augment=270.0)


def test_scale_augment_scales_training_clouds_by_one_factor_per_garment(smoke_shards):
    shards = smoke_shards.load("train")
    factors = {DEFORM: [], OBJECT: []}
    for i in range(8):
        a, b = (
            PairDataset(
                shards,
                PairConfig(points=256, positives=4, scale_augment=s, mirror_augment=False),
                length=8,
            )[i]
            for s in (0.0, 0.3)
        )
        assert all(np.array_equal(a[k], b[k]) for k in a if k not in ("points_a", "points_b"))
        f = []
        for key in ("points_a", "points_b"):
            radius = [np.linalg.norm(c[key] - c[key].mean(0), axis=1) for c in (a, b)]
            f.append(np.median(radius[1] / radius[0]))
            np.testing.assert_allclose(radius[1], f[-1] * radius[0], rtol=1e-4, atol=1e-6)
            np.testing.assert_allclose(a[key].mean(0), b[key].mean(0), atol=1e-5)
        factors[int(a["kind"])].append(f)
    f = np.array(factors[DEFORM])
    assert len(f) and np.allclose(f[:, 0], f[:, 1]) and np.all(np.abs(f - 1) <= 0.3)
    f = np.array(factors[OBJECT])  # one factor per garment of a cross-object pair
    assert len(f) and not np.allclose(f[:, 0], f[:, 1]) and np.all(np.abs(f - 1) <= 0.3)
    fixed = PairDataset(shards, PairConfig(points=256, positives=4, scale_augment=0.3), length=2,
                        fixed=True)[1]  # fmt: skip
    fixed_plain = PairDataset(shards, PairConfig(points=256, positives=4), length=2, fixed=True)[1]
    assert np.array_equal(fixed["points_a"], fixed_plain["points_a"])  # validation: never scaled
    with pytest.raises(ValueError, match="scale_augment"):
        PairConfig(scale_augment=1.0)


def test_stretch_augment_stretches_each_horizontal_axis_by_its_own_factor(smoke_shards):
    shards = smoke_shards.load("train")
    factors = {DEFORM: [], OBJECT: []}
    for i in range(8):
        a, b = (
            PairDataset(
                shards,
                PairConfig(points=256, positives=4, stretch_augment=t, mirror_augment=False),
                length=8,
            )[i]
            for t in (0.0, 0.3)
        )
        assert all(np.array_equal(a[k], b[k]) for k in a if k not in ("points_a", "points_b"))
        f = []
        for key in ("points_a", "points_b"):
            offsets = [c[key] - c[key].mean(0) for c in (a, b)]  # (N, 3) each
            per_axis = [  # least-squares factor of each axis x, y, z
                (offsets[1][:, k] @ offsets[0][:, k]) / (offsets[0][:, k] @ offsets[0][:, k])
                for k in range(3)
            ]
            np.testing.assert_allclose(offsets[1], offsets[0] * per_axis, rtol=1e-4, atol=1e-6)
            f.append(per_axis)
        factors[int(a["kind"])].append(f)
    for kind in (DEFORM, OBJECT):
        f = np.array(factors[kind])  # (pairs, 2 clouds, 3 axes)
        assert len(f) and np.allclose(f[..., 2], 1) and np.all(np.abs(f - 1) <= 0.3 + 1e-6)
        assert not np.allclose(f[..., 0], f[..., 1])  # x and y each by its own factor
    f = np.array(factors[DEFORM])
    assert np.allclose(f[:, 0], f[:, 1])  # the same garment: one stretch for both clouds
    f = np.array(factors[OBJECT])
    assert not np.allclose(f[:, 0], f[:, 1])  # two garments: one stretch each
    config = PairConfig(points=256, positives=4, stretch_augment=0.3)
    fixed = PairDataset(shards, config, length=2, fixed=True)[1]
    fixed_plain = PairDataset(shards, PairConfig(points=256, positives=4), length=2, fixed=True)[1]
    assert np.array_equal(fixed["points_a"], fixed_plain["points_a"])  # validation: never stretched
    with pytest.raises(ValueError, match="stretch_augment"):
        PairConfig(stretch_augment=-0.1)


def test_mirror_augment_mirrors_both_clouds_of_half_the_training_pairs(smoke_shards):
    shards = smoke_shards.load("train")
    plain, mirroring = (
        PairDataset(shards, PairConfig(points=256, positives=4, mirror_augment=m), length=16)
        for m in (False, True)
    )
    mirrored = 0
    for i in range(16):
        a, b = plain[i], mirroring[i]  # the same draws; only the mirror differs
        assert all(np.array_equal(a[k], b[k]) for k in a if k not in ("points_a", "points_b"))
        flips = []
        for key in ("points_a", "points_b"):
            x, centre = a[key][:, 0], a[key][:, 0].mean()
            np.testing.assert_array_equal(a[key][:, 1:], b[key][:, 1:])
            flips.append(np.allclose(b[key][:, 0], 2 * centre - x, atol=1e-5))
            assert flips[-1] or np.array_equal(a[key], b[key])
        assert flips[0] == flips[1]  # both clouds of a pair, or neither
        mirrored += flips[0]
    assert 0 < mirrored < 16
    config = PairConfig(points=256, positives=4, mirror_augment=True)
    fixed = PairDataset(shards, config, length=4, fixed=True)
    fixed_plain = PairDataset(shards, PairConfig(points=256, positives=4), length=4, fixed=True)
    for i in range(4):  # validation and test pairs: never mirrored
        assert np.array_equal(fixed[i]["points_a"], fixed_plain[i]["points_a"])
    with pytest.raises(ValueError, match=r"pairs\.mirror_augment"):
        PairConfig(mirror_augment="yes")


def test_train_points_cut_only_the_training_pairs_clouds(smoke_shards):
    shards = smoke_shards.load("train")
    config = PairConfig(points=256, train_points=128, positives=4)
    for i in range(4):
        pair = PairDataset(shards, config, length=4)[i]
        assert pair["points_a"].shape == pair["points_b"].shape == (128, 3)
        for key in ("positive_a", "positive_b"):  # every index names a point of its cloud
            assert pair[key].max() < 128
    fixed = PairDataset(shards, config, length=2, fixed=True)[1]
    plain = PairDataset(shards, PairConfig(points=256, positives=4), length=2, fixed=True)[1]
    assert fixed["points_a"].shape == (256, 3)  # validation and test pairs keep points
    assert np.array_equal(fixed["points_a"], plain["points_a"])
    assert PairConfig.from_dict({"points": 256, "train_points": None}).train_points is None
    for bad in (0, 2.5, "5000"):
        with pytest.raises(ValueError, match=r"pairs\.train_points"):
            PairConfig(train_points=bad)


def _pair_keys(loader, epochs: int) -> list[list[bytes]]:
    """What identifies each pair drawn, per epoch: its clouds' point choice and positives."""
    return [
        [
            b["points_a"][i].numpy().tobytes() + b["positive_a"][i].numpy().tobytes()
            for b in loader
            for i in range(len(b["points_a"]))
        ]
        for _ in range(epochs)
    ]


@pytest.mark.parametrize("workers", [0, 2])
def test_training_pairs_differ_across_epochs_and_workers(smoke_shards, workers):
    config = PairConfig(points=256, positives=4, negatives=4)
    dataset = PairDataset(smoke_shards.load("train"), config, length=6, kinds=("deform",))
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=2, num_workers=workers, persistent_workers=workers > 0
    )
    epochs = _pair_keys(loader, 3)
    drawn = [key for epoch in epochs for key in epoch]
    assert len(drawn) == 18 and len(set(drawn)) == 18  # no pair twice, in any epoch or worker


def test_pair_dataset_and_datamodule(smoke_shards):
    config = PairConfig(points=512, positives=4, negatives=6)
    dataset = PairDataset(
        smoke_shards.load("val") + smoke_shards.load("test"), config, length=6, seed=1, fixed=True
    )
    first, again = dataset[3], dataset[3]
    assert all(np.array_equal(first[k], again[k]) for k in first)  # fixed pairs are fixed
    module = SelfPlayDataModule(smoke_shards, config, batch_size=2, steps_per_epoch=2)
    module.setup("fit")
    with pytest.raises(ValueError, match="no training phase"):
        module.train_dataloader()
    module.pair_kinds.add("deform")
    batch = next(iter(module.train_dataloader()))
    assert batch["points_a"].shape == (2, 512, 3) and batch["points_a"].dtype == torch.float32
    assert (batch["kind"] == DEFORM).all() and batch["same_garment"].all()
    # each pair names the shard its cloud b comes from (the garment the intervals resample)
    assert batch["garment_b"].dtype == torch.int64
    assert 0 <= int(batch["garment_b"].min()) <= int(batch["garment_b"].max()) < 3
    # validation on held-out garments and, beside it, on fixed pairs of training garments
    assert len(module.val_dataloader()) == 1 and module.val_splits == ["val"]
    module = SelfPlayDataModule(
        smoke_shards, config, batch_size=2, steps_per_epoch=2, val_pairs=2, val_train_pairs=3
    )
    module.setup("fit")
    loaders = module.val_dataloader()
    assert module.val_splits == ["val", "train"] and [len(x.dataset) for x in loaders] == [2, 3]
    with pytest.raises(ValueError, match="val_train_pairs=-1"):
        SelfPlayDataModule(smoke_shards, config, val_train_pairs=-1)
    # a pair says whether one of its clouds is the flat state (state 0)
    shard, rng = smoke_shards.load("val")[0], np.random.default_rng(0)
    assert shard.num_states >= 3
    for states, from_flat in (((0, 2), True), ((2, 0), True), ((1, 2), False)):
        views = [view(shard, state, 512, rng) for state in states]
        assert make_pair(*views, DEFORM, config, rng)["from_flat"] == from_flat
    with pytest.raises(ValueError, match="pair kinds"):
        PairDataset(smoke_shards.load("train"), config, length=1, kinds=("pose",))
    with pytest.raises(ValueError, match=r"pairs\.points"):
        PairConfig(points=0)
    with pytest.raises(ValueError, match="unknown pairs setting"):
        PairConfig.from_dict({"positive": 3})


def test_generation_resumes(smoke_run):
    _, cfg, _, out = smoke_run
    _, data = prepare_data(cfg, progress=False)
    assert str(data.directory) == out["data"]  # same config, same data set
    kept = data.splits["train"][0].stat().st_mtime_ns
    lost = data.splits["val"][0]
    before = Shard.load(lost)
    lost.unlink()  # as if the run died before this garment's shard was written
    _, again = prepare_data(cfg, progress=False)
    assert again.splits["train"][0].stat().st_mtime_ns == kept  # finished garments are kept
    redone = Shard.load(lost)
    assert redone.garment == before.garment and redone.num_states == before.num_states


def test_parts_split_the_garments(smoke_run):
    from omegaconf import OmegaConf

    from ugm.data import SelfPlayConfig, generate_selfplay, make_garment_set

    _, cfg, _, out = smoke_run
    data_dir = Path(cfg.paths.data_dir)
    counts = OmegaConf.to_container(cfg.data.garments)
    garments = make_garment_set("tops", counts, root=data_dir / "garments", resolution="tiny",
                                progress=False)  # fmt: skip
    selfplay = OmegaConf.to_container(cfg.data.selfplay)
    odd = Path(out["data"]) / "train" / "000001.npz"
    kept = odd.read_bytes()
    odd.unlink()  # part 1's garment is missing: part 0 must not make it
    try:
        config = SelfPlayConfig.from_dict({**selfplay, "part": 0, "parts": 2})
        data = generate_selfplay(garments, root=data_dir / "selfplay", progress=False,
                                 sim_config=OmegaConf.to_container(cfg.sim), config=config)  # fmt: skip
        assert str(data.directory) == out["data"]  # the parts fill one data set
        assert [p.name for p in data.splits["train"]] == ["000000.npz", "000002.npz"]
        assert not odd.exists()
    finally:
        odd.write_bytes(kept)
    with pytest.raises(ValueError, match="part must be"):
        SelfPlayConfig(part=2, parts=2)
    with pytest.raises(ValueError, match="held_out_states must be null or an int >= 1, got 0"):
        SelfPlayConfig(held_out_states=0)


def test_multirun_launcher_runs_the_parts(smoke_run):
    """``ugm-generate -m hydra/launcher=joblib``: one job per part fills its own garments."""
    root, cfg, _, out = smoke_run
    train = Path(out["data"]) / "train"
    lost = [train / "000000.npz", train / "000001.npz"]  # one garment of each part
    kept = [path.read_bytes() for path in lost]
    before = [Shard.load(path) for path in lost]
    for path in lost:
        path.unlink()
    command = [
        sys.executable, "-m", "ugm.data.generate", "-m", "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2", "category=tops", "experiment=smoke", f"paths.root_dir={root}",
        f"paths.data_dir={cfg.paths.data_dir}", "data.selfplay.workers=1",
        "data.selfplay.parts=2", "data.selfplay.part=0,1",
    ]  # fmt: skip
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        for path, shard in zip(lost, before, strict=True):
            again = Shard.load(path)
            assert again.garment == shard.garment and again.num_states == shard.num_states
    finally:  # later tests read these shards: a failed run must not take them away
        for path, data in zip(lost, kept, strict=True):
            if not path.exists():
                path.write_bytes(data)
    sweeps = list((Path(root) / "outputs" / "multirun" / "generate" / "tops").glob("*/part*"))
    assert sorted(p.name for p in sweeps) == ["part0", "part1"]

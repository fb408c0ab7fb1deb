"""The learner on simulated data: phases, overfitting one batch, checkpoints, resume, DDP."""

from __future__ import annotations

import csv
import itertools
import os
import signal
import subprocess
import sys
import time

import lightning as L
import numpy as np
import pytest
import torch

from ugm.data.pairs import PairConfig, PairDataset
from ugm.learn import (
    CoarseToFine,
    CorrespondenceLearner,
    CrossDeformation,
    CrossObject,
    Descriptor,
)
from ugm.learn.learner import lr_scale
from ugm.learn.phases import gather_points

SMALL = {"centres": [256, 64, 16, 4], "neighbours": [32, 32, 16, 4]}


@pytest.fixture(scope="module")
def batch(smoke_shards):
    """Two cross-deformation and two cross-object pairs."""
    config = PairConfig(points=512, positives=12, negatives=24)
    shards = smoke_shards.load("train")
    items = [
        PairDataset(shards, config, length=2, kinds=(kind,), seed=3, fixed=True)[i]
        for kind in ("deform", "object")
        for i in range(2)
    ]
    return torch.utils.data.default_collate(items)


class _Learner(CorrespondenceLearner):
    """The learner with its phases given directly (no Trainer)."""

    def __init__(self, phases, **kw):
        super().__init__(**kw)
        self._phases = phases

    def phases(self):
        return self._phases

    def log(self, *args, **kwargs):
        pass


def total_loss(learner, batch):
    features_a, features_b = learner._features(batch)
    terms = [p.loss(learner, batch, features_a, features_b) for p in learner.phases()]
    return sum(t for t in terms if t is not None)


@pytest.mark.parametrize("negatives", ["sampled", "all"])
def test_one_batch_is_learned(batch, negatives):
    torch.manual_seed(0)
    phases = [CrossDeformation(negatives=negatives), CrossObject(negatives=negatives)]
    learner = _Learner(phases, model=SMALL)
    optimiser = torch.optim.Adam(learner.parameters(), lr=1e-3)
    losses = []
    for _ in range(15):
        loss = total_loss(learner, batch)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert np.isfinite(losses).all()
    assert losses[-1] < 0.7 * losses[0], losses


def test_phase_terms(batch):
    torch.manual_seed(0)
    learner = _Learner([], model=SMALL)
    features_a, features_b = learner._features(batch)
    assert gather_points(features_a, batch["positive_a"]).shape == (4, 12, 512)
    cd = CrossDeformation().loss(learner, batch, features_a, features_b)
    assert cd is not None and torch.isfinite(cd) and cd > 0
    # with no cross-object pair in it, CO has nothing to say about a deform-only batch
    deform_only = {**batch, "kind": torch.zeros_like(batch["kind"])}
    assert CrossObject().loss(learner, deform_only, features_a, features_b) is None
    # an untrained net makes mistakes everywhere: C2F finds them and gives a finite term
    c2f = CoarseToFine(alpha=-1.0, beta=0.05, mistakes=16, random_queries=0)
    term = c2f.loss(learner, batch, features_a, features_b)
    assert term is not None and torch.isfinite(term)
    term.backward()
    # its queries are the model's own mistakes: each one's best match lies beyond beta from the
    # true match, and every hard negative is a wrong point (farther than beta), weighted by it
    with torch.no_grad():
        flat_a, flat_b = batch["flat_a"][0], batch["flat_b"][0]
        query, truth, hard, weight, mistakes, candidates = c2f._mine(
            features_a[0], features_b[0], flat_a, flat_b, 0.005
        )
        assert 0 < len(query) <= 16 and 0 < mistakes <= candidates
        assert ((flat_a[query] - flat_b[truth]).norm(dim=-1) < 0.005).all()  # true matches
        best = (features_a[0][query] @ features_b[0].T).argmax(-1)
        assert ((flat_b[best] - flat_b[truth]).norm(dim=-1) > c2f.beta).all()  # mistakes
        wrong = (flat_b[hard] - flat_b[truth][:, None]).norm(dim=-1)  # (Q, k)
        assert (wrong > c2f.beta).all()
        torch.testing.assert_close(weight, wrong / c2f.beta)
    with pytest.raises(ValueError, match="start < stop"):
        CrossDeformation(start=0.5, stop=0.5)
    with pytest.raises(ValueError, match="negatives must be one of"):
        CrossObject(negatives="hard")
    assert CoarseToFine(start=0.8).active(80, 100) and not CoarseToFine(start=0.8).active(79, 100)


def test_the_learning_rate_warms_up_then_follows_its_schedule(batch):
    cosine = {"schedule": "cosine", "warmup_steps": 10, "total_steps": 110, "floor": 0.1}
    scales = [lr_scale(step, **cosine) for step in range(111)]
    assert scales[0] == pytest.approx(0.1) and scales[9] == pytest.approx(1.0)  # linear warm-up
    assert all(a >= b for a, b in itertools.pairwise(scales[9:]))  # then only down
    assert scales[60] == pytest.approx(0.55) and scales[110] == pytest.approx(0.1)
    assert lr_scale(500, schedule="constant", warmup_steps=0, total_steps=10, floor=0.1) == 1.0
    # in a run the optimiser follows it step by step, down to the floor at max_steps
    learner = CorrespondenceLearner(model=SMALL, lr=1e-3, lr_schedule="cosine", lr_floor=0.5)
    loader = torch.utils.data.DataLoader([batch] * 4, batch_size=None)
    trainer = L.Trainer(
        max_steps=4,
        accelerator="cpu",
        callbacks=[CrossDeformation()],
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.fit(learner, train_dataloaders=loader)
    assert trainer.optimizers[0].param_groups[0]["lr"] == pytest.approx(0.5e-3)
    for bad, match in [
        ({"lr_schedule": "step"}, "trainer.lr_schedule must be one of"),
        ({"warmup_steps": -1}, "trainer.warmup_steps must be >= 0"),
        ({"lr_floor": 2.0}, "trainer.lr_floor must be a fraction"),
    ]:
        with pytest.raises(ValueError, match=match):
            CorrespondenceLearner(model=SMALL, **bad)


def test_checkpoint_is_plain_data_and_loads(smoke_run, smoke_shards):
    _, _, run_dir, out = smoke_run
    ckpt = torch.load(out["ckpt"], map_location="cpu", weights_only=True)
    assert ckpt["hyper_parameters"]["category"] == "tops"
    assert ckpt["hyper_parameters"]["phases"] == ["cd", "co", "c2f"]  # FA follows: ugm-adapt
    d = Descriptor.load(out["ckpt"])
    shard = smoke_shards.load("test")[0]
    features = d.features(shard.points[1])
    assert features.shape == (len(shard.points[1]), 512) and features.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-4)
    index, score = d.match(features[:5], shard.points[1])
    assert index.shape == (5,) and index.dtype == np.int64
    np.testing.assert_allclose(score, 1.0, atol=1e-4)  # each point matches itself best
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        d.features(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="NaN"):
        d.features(np.full((2000, 3), np.nan))
    with pytest.raises(FileNotFoundError, match=r"nowhere\.ckpt"):
        Descriptor.load(run_dir / "nowhere.ckpt")
    both = Descriptor.load(out["ckpt"], mirror_ensemble=True)  # the cloud's and its mirror's
    features = both.features(shard.points[1])
    assert features.shape == (len(shard.points[1]), 1024) and both.model is not both.network
    np.testing.assert_allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-4)
    np.testing.assert_allclose(both.match(features[:5], shard.points[1])[1], 1.0, atol=1e-4)


def _ugm_train(smoke_run, *overrides):
    root, cfg, *_ = smoke_run
    env = {**os.environ, "WANDB_SILENT": "true"}
    cmd = [sys.executable, "-m", "ugm.train", "experiment=smoke", f"paths.root_dir={root}",
           f"paths.data_dir={cfg.paths.data_dir}", *overrides]  # fmt: skip
    return subprocess.Popen(cmd, env=env, cwd=root, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)  # fmt: skip


def test_training_resumes_after_a_crash(smoke_run):
    runs = smoke_run[0] / "outputs" / "train" / "tops"
    overrides = ["trainer.max_steps=18", "logger.wandb.mode=disabled"]

    def unfinished():
        return [p.parent.parent for p in runs.glob("*/checkpoints/last.ckpt")
                if not (p.parent.parent / "model.ckpt").exists()]  # fmt: skip

    proc = _ugm_train(smoke_run, *overrides)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not unfinished():
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)  # a crash: no clean shutdown
    proc.wait()
    crashed = unfinished()
    assert len(crashed) == 1, "the killed run should have left a checkpoint and no model"
    step = torch.load(crashed[0] / "checkpoints" / "last.ckpt", weights_only=True)["global_step"]
    assert 0 < step < 18
    proc = _ugm_train(smoke_run, *overrides)
    log, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, log[-3000:]
    assert f"resuming from {crashed[0]}" in log
    done = [p for p in runs.glob("*/model.ckpt") if p.parent.name != "first"]
    assert len(done) == 1
    assert torch.load(done[0], weights_only=True)["global_step"] == 18


def test_a_finished_run_continues_from_its_checkpoint_to_more_steps(smoke_run):
    """``resume=<model.ckpt>`` with a larger ``max_steps``: one training spread over several
    sessions (a GPU lease each, each on fresh self-play data) continues its step count,
    optimiser and learning curve instead of starting again."""
    root, _, run_dir, _ = smoke_run
    first = torch.load(run_dir / "model.ckpt", weights_only=False)
    more = root / "continued"
    proc = _ugm_train(smoke_run, "trainer.max_steps=18", f"resume={run_dir / 'model.ckpt'}",
                      f"hydra.run.dir={more}", "logger.wandb.mode=disabled")  # fmt: skip
    log, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, log[-3000:]
    assert f"resuming from {run_dir / 'model.ckpt'}" in log
    ckpt = torch.load(more / "model.ckpt", weights_only=False)
    assert first["global_step"] == 12 and ckpt["global_step"] == 18
    steps = [point["step"] for point in ckpt["learning_curve"]]
    assert steps[: len(first["learning_curve"])] == [p["step"] for p in first["learning_curve"]]
    assert max(steps) == 18  # the curve goes on past the first run's end
    moments = ckpt["optimizer_states"][0]["state"][0]["step"]
    assert int(moments) == 18  # Adam's own step count went on too: its moments were kept
    with open(more / "csv" / "version_0" / "metrics.csv") as f:
        logged = [row for row in csv.DictReader(f) if row["train/lr"]]
    assert logged and min(int(row["step"]) for row in logged) > 12  # no step trained twice
    # the cosine rate runs on to the new end (at the old one it would stay at its floor)
    floor = first["hyper_parameters"]["lr"] * first["hyper_parameters"]["lr_floor"]
    assert max(float(row["train/lr"]) for row in logged) > 1.5 * floor


def test_a_run_cut_off_resumes_in_its_own_run_directory(tmp_path):
    from ugm.train import resumable_checkpoint

    run = tmp_path / "outputs" / "dense"  # hydra.run.dir, the same on the second call
    (run / "checkpoints").mkdir(parents=True)
    (run / "run_key.txt").write_text("abc\n")
    (run / "checkpoints" / "last.ckpt").write_bytes(b"")
    assert resumable_checkpoint(run, "abc") == run / "checkpoints" / "last.ckpt"
    assert resumable_checkpoint(run, "other") is None  # another config starts afresh
    (run / "model.ckpt").write_bytes(b"")
    assert resumable_checkpoint(run, "abc") is None  # a finished run is not resumed


def test_ddp_on_two_cpu_processes(smoke_run):
    root, *_ = smoke_run
    proc = _ugm_train(
        smoke_run,
        "trainer=ddp",
        "trainer.accelerator=cpu",
        "trainer.devices=2",
        "trainer.max_steps=4",
        "logger.wandb.mode=disabled",
        "hydra.run.dir=outputs/ddp",
    )
    log, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, log[-3000:]
    assert "distributed_backend=gloo" in log and "All distributed processes registered" in log
    ckpt = torch.load(root / "outputs" / "ddp" / "model.ckpt", weights_only=True)
    assert ckpt["global_step"] == 4


def test_eval_corr_on_a_checkpoint(smoke_run, tmp_path):
    from ugm import conf
    from ugm.learn.evaluate import run_eval

    _, smoke_cfg, _, out = smoke_run
    cfg = conf.compose("eval_corr", [f"ckpt={out['ckpt']}", "pairs=6"])
    metrics = run_eval(cfg, tmp_path)
    assert metrics["ours/deform/queries"] > 0 and "geometric/object/mean_error_cm" in metrics
    # each method against geometry on the same queries, with its interval over the garments
    ratio = metrics["ours/deform/mean_error_cm"] / metrics["geometric/deform/mean_error_cm"]
    assert metrics["ours/deform/vs_geometric"] == pytest.approx(ratio, rel=1e-4)
    low, high = metrics["ours/deform/vs_geometric_low"], metrics["ours/deform/vs_geometric_high"]
    assert low <= metrics["ours/deform/vs_geometric"] <= high
    assert 1 <= metrics["deform/garments"] <= smoke_cfg.data.garments.test
    assert (tmp_path / "metrics.json").is_file() and (tmp_path / "correspondence.png").is_file()
    from ugm.report import find_runs, read_run

    (run,) = [read_run(p) for p in find_runs(tmp_path)]
    assert run.job_type == "eval_corr" and run.config["ablation"] == "full"
    assert run.summary["ours/all/mean_error_cm"] == pytest.approx(metrics["ours/all/mean_error_cm"])
    assert run.config["mirror_ensemble"] is False
    # the test-time mirror ensemble: ours changes, the baselines and the queries do not
    cfg = conf.compose("eval_corr", [f"ckpt={out['ckpt']}", "pairs=6", "mirror_ensemble=true"])
    ensemble = run_eval(cfg, tmp_path / "ensemble")
    assert ensemble["ours/all/queries"] == metrics["ours/all/queries"]
    assert ensemble["geometric/all/mean_error_cm"] == metrics["geometric/all/mean_error_cm"]
    assert ensemble["untrained/all/mean_error_cm"] == metrics["untrained/all/mean_error_cm"]
    assert ensemble["ours/all/mean_error_cm"] != metrics["ours/all/mean_error_cm"]
    (run,) = [read_run(p) for p in find_runs(tmp_path / "ensemble")]
    assert run.config["mirror_ensemble"] is True
    cfg = conf.compose("eval_corr", [f"ckpt={tmp_path / 'none.ckpt'}"])
    with pytest.raises(FileNotFoundError, match=r"none\.ckpt"):
        run_eval(cfg, tmp_path)
    # another self-play directory from the command line (e.g. imported garments' shards)
    cfg = conf.compose("eval_corr", [f"ckpt={out['ckpt']}", f"selfplay_dir={tmp_path / 'nowhere'}"])
    with pytest.raises(FileNotFoundError, match="set selfplay_dir="):
        run_eval(cfg, tmp_path)


def test_descriptor_measures_on_its_own_runs_shards(tmp_path):
    """A self-play directory is shared by runs with other garment counts: a checkpoint is
    measured on the shards its own run listed, a directory given on the command line on all."""
    from ugm.learn.descriptor import Descriptor
    from ugm.models import PointNet2

    for name in ("2000000.npz", "2000001.npz", "000010.npz"):  # the last: another run's
        (tmp_path / "test").mkdir(exist_ok=True)
        (tmp_path / "test" / name).touch()
    hparams = {"data": str(tmp_path), "shards": {"test": ["2000000.npz", "2000001.npz"]}}
    descriptor = Descriptor(PointNet2(), category="tops", hparams=hparams)
    own = descriptor.shard_paths("test")
    assert [p.name for p in own] == ["2000000.npz", "2000001.npz"]
    assert len(descriptor.shard_paths("test", tmp_path)) == 3
    (tmp_path / "test" / "2000001.npz").unlink()
    with pytest.raises(FileNotFoundError, match=r"2000001\.npz"):
        descriptor.shard_paths("test")
    older = Descriptor(PointNet2(), category="tops", hparams={"data": str(tmp_path)})
    assert len(older.shard_paths("test")) == 2  # a checkpoint that lists none: every shard
    with pytest.raises(FileNotFoundError, match="set eval_data="):
        older.shard_paths("val", option="eval_data")


def test_wandb_logger_stays_offline_after_another_run_in_the_process(tmp_path):
    """An evaluation's offline wandb run first (wandb then ignores a later ``WANDB_MODE``, which
    is how Lightning's ``offline=True`` speaks), then the training's logger: still offline,
    never a login prompt."""
    import wandb

    from ugm import conf
    from ugm.train import make_loggers

    os.environ.setdefault("WANDB_SILENT", "true")
    wandb.init(mode="offline", dir=str(tmp_path), project="ugm").finish()
    cfg = conf.compose("train", ["experiment=smoke"])
    *_, logger = make_loggers(cfg, tmp_path, ablation="full")
    try:
        assert logger.experiment.settings.mode == "offline"
    finally:
        logger.experiment.finish()


def test_the_ratio_to_geometry_is_resampled_by_garment():
    from ugm.learn.correspondence import ratio_interval

    rng = np.random.default_rng(0)
    reference = rng.uniform(0.05, 0.15, size=300)  # (Q,) m
    garments = np.repeat(np.arange(6), 50)  # 6 garments x 50 queries
    # half of geometry's error everywhere: the ratio is 0.5 whatever garments are drawn
    assert ratio_interval(0.5 * reference, reference, garments) == pytest.approx((0.5, 0.5, 0.5))
    # half of geometry's error on five garments, twice it on one: the mean ratio is 0.75, but
    # a draw with the bad garment three times or more (6% of draws) is above 1, so the
    # interval spans 1
    errors = 0.5 * reference
    errors[garments == 5] *= 4
    ratio, low, high = ratio_interval(errors, reference, garments)
    assert ratio < 1 < high and low < ratio
    # the same queries treated as independent would be narrower: resampling is by garment
    _, low_q, high_q = ratio_interval(errors, reference, np.arange(300))
    assert high - low > 2 * (high_q - low_q)
    assert np.isnan(ratio_interval(np.zeros(0), np.zeros(0), np.zeros(0))).all()


def test_deform_errors_are_split_by_whether_a_cloud_is_flat():
    from ugm.data.pairs import DEFORM, OBJECT
    from ugm.learn.correspondence import match_errors, summarize

    # three pairs of 4 points on a line 1 cm apart: deform from flat, deform between two moved
    # states, object; each predicts one point further along than its truth (index 0 -> 1)
    flat = torch.tensor([[i * 0.01, 0.0, 0.0] for i in range(4)]).expand(3, 4, 3)
    batch = {
        "flat_b": flat,
        "positive_b": torch.zeros(3, 1, dtype=torch.int64),
        "positive_valid": torch.ones(3, 1, dtype=torch.bool),
        "kind": torch.tensor([DEFORM, DEFORM, OBJECT]),
        "from_flat": torch.tensor([True, False, False]),
    }
    predicted = torch.tensor([[1], [2], [3]])  # errors 1, 2 and 3 cm
    errors, kinds = match_errors(predicted, batch)
    metrics = summarize(errors.numpy(), kinds.numpy())
    assert metrics["deform_from_flat/mean_error_cm"] == pytest.approx(1.0)
    assert metrics["deform_moved/mean_error_cm"] == pytest.approx(2.0)
    assert metrics["deform/mean_error_cm"] == pytest.approx(1.5)
    assert metrics["object/mean_error_cm"] == pytest.approx(3.0)
    assert metrics["all/queries"] == 3 and metrics["deform/queries"] == 2
    # a batch without the flag (functional pairs) keeps its kinds
    del batch["from_flat"]
    metrics = summarize(*(t.numpy() for t in match_errors(predicted, batch)))
    assert metrics["deform_from_flat/queries"] == 2 and "deform_moved/queries" not in metrics


def test_a_bad_trainer_setting_fails_before_the_self_play(tmp_path):
    from lightning.pytorch.profilers import SimpleProfiler

    from ugm import conf
    from ugm.train import make_profiler, run

    assert make_profiler(None, tmp_path) is None
    profiler = make_profiler("simple", tmp_path)
    assert isinstance(profiler, SimpleProfiler) and profiler.dirpath == tmp_path
    overrides = ["experiment=smoke", f"paths.root_dir={tmp_path}", "trainer.profiler=bogus"]
    with pytest.raises(ValueError, match=r"trainer\.profiler .*'bogus'"):
        run(conf.compose("train", overrides), tmp_path / "run")
    assert not (tmp_path / "data").exists()  # nothing was simulated
    overrides[-1] = "phase.cd.negatives=every"
    with pytest.raises(ValueError, match="negatives must be one of"):
        run(conf.compose("train", overrides), tmp_path / "run")
    assert not (tmp_path / "data").exists()
    overrides[-1] = "trainer.progress_every_steps=0"
    with pytest.raises(ValueError, match=r"trainer\.progress_every_steps must be an int >= 1"):
        run(conf.compose("train", overrides), tmp_path / "run")
    assert not (tmp_path / "data").exists()


def test_the_progress_bar_refreshes_every_n_steps_and_at_the_epoch_end(monkeypatch):
    from types import SimpleNamespace

    from lightning.pytorch.callbacks import RichProgressBar

    from ugm.train import make_progress_bar

    refreshed = []
    monkeypatch.setattr(
        RichProgressBar, "on_train_batch_end", lambda self, t, m, o, b, i: refreshed.append(i)
    )
    bar = make_progress_bar(3)
    trainer = SimpleNamespace(num_training_batches=8)
    for batch_idx in range(8):
        bar.on_train_batch_end(trainer, None, None, None, batch_idx)
    assert refreshed == [2, 5, 7]  # steps 3 and 6, and the epoch's last
    assert isinstance(make_progress_bar(1), RichProgressBar)

"""Few-shot adaptation after training: functional pairs, what the FA fit changes (and what it
leaves), and ``ugm-adapt`` end to end on the smoke checkpoint with demos the simulator made."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from ugm.data.functional import FUNCTIONAL, FunctionalPairs
from ugm.data.pairs import traced_points, view
from ugm.learn import Descriptor, FewShotAdaptation
from ugm.learn.adapt import adapt
from ugm.learn.losses import info_nce
from ugm.learn.phases import gather_points
from ugm.tasks import DemoSet
from ugm.tasks.demos import Demo, DemoStage

KEYPOINTS = ("left_shoulder", "right_shoulder", "left_hem_corner", "right_hem_corner")


def demo_set(shards, state: int = 1) -> DemoSet:
    """One stage, the four corner keypoints, on each shard's self-play ``state``: the demos a
    person would click on those observations (hidden keypoints get a large error)."""
    demos = []
    for shard in shards:
        v = view(shard, state, shard.points.shape[1], np.random.default_rng(0))
        vertices = np.array([shard.garment.keypoints[n] for n in KEYPOINTS])
        found = traced_points(v, vertices)
        stage = DemoStage(
            "step1",
            KEYPOINTS,
            v.points,
            v.vertex_ids.astype(np.int64),
            np.where(found >= 0, found, 0),
            np.where(found >= 0, 0.0, 1.0).astype(np.float32),
        )
        demos.append(Demo(int(shard.garment.seed), "RAND", [stage]))
    return DemoSet("fold.test", "tops", "tiny", demos)


def test_functional_pairs_pair_point_for_point_and_keep_negatives_away():
    rng = np.random.default_rng(0)
    clouds = [[(rng.random((300, 3), dtype=np.float32) * 0.3, np.array([5, 17, -1]))]]
    clouds.append([(rng.random((400, 3), dtype=np.float32) * 0.3, np.array([9, 2, 40]))])
    pairs = FunctionalPairs(clouds, negatives=20, exclusion_radius=0.05, points=200, length=8)
    assert pairs.points == 200 and len(pairs) == 8
    for i in range(len(pairs)):
        item = pairs[i]
        assert item["kind"] == FUNCTIONAL and item["points_a"].shape == (200, 3)
        assert item["positive_valid"].tolist() == [True, True, False]  # -1: left out
        (a, ia), (b, ib) = (clouds[0][0], clouds[1][0])
        if not np.allclose(item["points_a"][item["positive_a"][:2]], a[ia[:2]]):
            (a, ia), (b, ib) = (b, ib), (a, ia)  # the pair came the other way round
        np.testing.assert_array_equal(item["points_a"][item["positive_a"][:2]], a[ia[:2]])
        np.testing.assert_array_equal(item["points_b"][item["positive_b"][:2]], b[ib[:2]])
        for p in range(2):
            positive = item["points_b"][item["positive_b"][p]]
            negatives = item["points_b"][item["negative_b"][p]]
            assert (np.linalg.norm(negatives - positive, axis=1) > 0.05).all()
    assert pairs[3]["negative_b"].tolist() == pairs[3]["negative_b"].tolist()  # item i is fixed
    with pytest.raises(ValueError, match="at least two"):
        FunctionalPairs(clouds[:1])
    with pytest.raises(ValueError, match="points=500"):
        FunctionalPairs(clouds, points=500)
    with pytest.raises(ValueError, match="no stage"):
        FunctionalPairs([[(a, np.array([-1, -1, -1]))], [(b, np.array([1, 2, 3]))]])


def calibrated(descriptor, shards):
    """The descriptor with each BatchNorm's running statistics set to those of its input over
    every state of ``shards`` (one pass, in eval mode). The smoke run's come from a dozen steps,
    far from converged, and give every point nearly one feature in eval mode; a longer
    training's would not."""

    def set_stats(bn, inputs):
        bn.running_mean.copy_(inputs[0].mean(0))
        bn.running_var.copy_(inputs[0].var(0))

    norms = [m for m in descriptor.model.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    hooks = [m.register_forward_pre_hook(set_stats) for m in norms]
    clouds = np.stack([s.points[k] for s in shards for k in range(s.num_states)])
    with torch.no_grad():
        descriptor.model(torch.as_tensor(clouds))
    for hook in hooks:
        hook.remove()
    return descriptor


@pytest.fixture(scope="module")
def adapted(smoke_run, smoke_shards, tmp_path_factory):
    """The smoke checkpoint (BatchNorm calibrated) adapted for a few steps to corner-keypoint
    demos on the three training garments."""
    torch.manual_seed(0)  # the same fit whatever ran before in this process
    ckpt = smoke_run[3]["ckpt"]
    trained = calibrated(Descriptor.load(ckpt), smoke_shards.load("train"))
    demos = demo_set(smoke_shards.load("train"))
    phase = FewShotAdaptation(demos=demos, negatives=32, points=512)
    out = tmp_path_factory.mktemp("adapt") / "model.ckpt"
    # lr below ugm-adapt's 1e-4: the smoke checkpoint's unit features are nearly one vector, so
    # its FA loss is sharp, and 8 Adam steps of 1e-4 overshoot (the loss rose 0.93 -> 0.98-1.19
    # over three seeds, while 3e-5 brought it to 0.45-0.49)
    record = {"task": "fold.test", "lr": 3e-5, "weight_decay": 0.0, "from": ckpt}
    adapt(trained, phase, out, adapted=record, steps=8, batch_size=2)
    return trained, Descriptor.load(out), phase, out


def _fa_terms(descriptor, phase) -> tuple[float, float]:
    """The FA loss on 16 fixed demo pairs, and by how much (cosine similarity) a functional
    point is nearer its positive than its negatives, on average."""
    pairs = phase.pairs(length=16)
    batch = torch.utils.data.default_collate([pairs[i] for i in range(len(pairs))])
    with torch.no_grad():
        clouds = torch.cat([batch["points_a"], batch["points_b"]])
        features_a, features_b = descriptor.model(clouds).chunk(2)
        rows = batch["positive_valid"]
        query = gather_points(features_a, batch["positive_a"])[rows]
        positive = gather_points(features_b, batch["positive_b"])[rows]
        negative = gather_points(features_b, batch["negative_b"])[rows]
        loss = info_nce(query, positive, negative, temperature=0.1)
        margin = (query * positive).sum(-1) - torch.einsum("qd,qmd->qm", query, negative).mean(-1)
    return float(loss), float(margin.mean())


def test_fa_changes_only_what_it_should(adapted, smoke_run):
    trained, tuned, phase, path = adapted
    before, after = trained.model.state_dict(), tuned.model.state_dict()
    assert before.keys() == after.keys()
    stats = [
        k for k in before if k.endswith(("running_mean", "running_var", "num_batches_tracked"))
    ]
    assert stats and all(torch.equal(before[k], after[k]) for k in stats)  # BatchNorm frozen
    weights = [k for k in before if k not in stats]
    assert any(not torch.equal(before[k], after[k]) for k in weights)
    # the demos' functional points now agree across garments: the FA term falls, and each is
    # nearer the same point of another demo than that demo's other points by more
    (loss_before, margin_before), (loss_after, margin_after) = (
        _fa_terms(trained, phase),
        _fa_terms(tuned, phase),
    )
    assert loss_after < 0.8 * loss_before and margin_after > margin_before + 0.05
    # every trained hyper-parameter kept, the adaptation recorded beside them
    assert {k: v for k, v in tuned.hparams.items() if k != "adapted"} == trained.hparams
    assert tuned.hparams["adapted"]["task"] == "fold.test"
    assert torch.load(path, weights_only=True)["global_step"] == 8


def test_fa_needs_a_few_demos_and_is_no_training_phase(smoke_shards):
    from conftest import compose_train
    from ugm.train import build_phases

    one = demo_set(smoke_shards.load("train")[:1])
    with pytest.raises(ValueError, match="2 to 5 demonstrations"):
        FewShotAdaptation(demos=one)
    with pytest.raises(ValueError, match="ugm-adapt"):
        build_phases(compose_train("+phase.fa={demos: 5}"))


def test_the_constant_feature_check_runs_the_reference_network_on_a_whole_demo_cloud(caplog):
    """ugm-adapt's check of a demo cloud's features ran the network on a 500-point subsample,
    which the reference layout (1,024 centres) refuses: every CPU-profile checkpoint failed."""
    from ugm.learn.adapt import _warn_if_constant
    from ugm.models import PointNet2

    torch.manual_seed(0)
    descriptor = Descriptor(PointNet2(), category="tops")  # 1,024 centres, as ugm-train's
    cloud = np.random.default_rng(0).uniform(-0.3, 0.3, (3000, 3)).astype(np.float32)
    cloud[:, 2] *= 0.05  # a garment's thin slab on the table
    with caplog.at_level("WARNING", logger="ugm"):
        _warn_if_constant(descriptor, cloud, "fresh.ckpt")  # no error
    assert "nearly one feature" in caplog.text  # an untrained network in eval mode is constant


def test_ugm_adapt_end_to_end(smoke_run, adapted, tmp_path):
    """``ugm-adapt`` on the smoke checkpoint: two fold demos recorded in the simulator, a short
    fit, the task's points on the held-out garments before and after, the report's table."""
    root, cfg, _, out = smoke_run
    env = {**os.environ, "WANDB_SILENT": "true"}
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "ugm.learn.adapt", "experiment=smoke", f"paths.root_dir={root}",
           f"paths.data_dir={cfg.paths.data_dir}", f"ckpt={out['ckpt']}", "task=fold",
           "strategy=left-right", "shots=2", "observe_points=1500", "fa.steps=4",
           "fa.batch_size=2", "fa.negatives=32", "device=cpu", f"hydra.run.dir={run_dir}"]  # fmt: skip
    done = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    tuned = Descriptor.load(run_dir / "model.ckpt")
    record = tuned.hparams["adapted"]
    assert record["task"] == "fold.left-right" and record["shots"] == 2
    assert record["demo"].endswith("2shot.npz") and os.path.isfile(record["demo"])
    assert tuned.hparams["phases"] == ["cd", "co", "c2f"] and tuned.hparams["ablation"] == "full"
    metrics = json.loads((run_dir / "metrics.json").read_text())
    states = 2 * (cfg.data.selfplay.held_out_states + 1)  # 2 test garments, flat + moves
    assert metrics["queries"] == states * 4  # 4 points a state
    for method in ("before", "after", "oracle"):
        assert 0 <= metrics[f"{method}/acc_2cm"] <= metrics[f"{method}/acc_5cm"] <= 1
        assert metrics[f"{method}/step1/pick0/mean_error_cm"] >= 0
    assert metrics["oracle/mean_error_cm"] <= metrics["before/mean_error_cm"]
    assert (run_dir / "task_points.png").stat().st_size > 10_000
    assert f"fold.left-right points on {states} held-out test states" in done.stdout + done.stderr

    from ugm.report import build_tables, find_runs, read_run

    (run,) = [read_run(p) for p in find_runs(run_dir)]
    assert run.job_type == "eval_adapt" and run.config["task"] == "fold.left-right"
    table = build_tables([run])["adaptation"]
    assert f"| tops | fold.left-right | ours | 2 | {metrics['before/mean_error_cm']:.2f} |" in table

    # an adapted checkpoint is not adapted again; the error names where it came from
    from ugm import conf
    from ugm.learn.adapt import run_adapt

    again = conf.compose("adapt", [*cmd[3:6], f"ckpt={adapted[3]}", "task=fold"])
    with pytest.raises(ValueError, match=f"already adapted.*{out['ckpt']}"):
        run_adapt(again, tmp_path / "again")


def _cd_loss(descriptor, pairs) -> float:
    """The CD term (all negatives) of ``descriptor`` on the fixed self-play ``pairs``."""
    from types import SimpleNamespace

    from ugm.learn.phases import CrossDeformation

    batch = torch.utils.data.default_collate([pairs[i] for i in range(len(pairs))])
    learner = SimpleNamespace(hparams=descriptor.hparams, temperature=0.1)
    with torch.no_grad():
        clouds = torch.cat([batch["points_a"], batch["points_b"]])
        features_a, features_b = descriptor.model(clouds).chunk(2)
        term = CrossDeformation(negatives="all").loss(learner, batch, features_a, features_b)
    return float(term)


def test_rehearsal_keeps_the_trained_correspondence_while_fa_fits_the_demos(
    adapted, smoke_run, smoke_shards, tmp_path
):
    """With ``rehearsal.weight`` the FA fit also takes the checkpoint's CD and CO terms on its
    own self-play training pairs, one beside each demo pair. The same demos, seed and steps as
    the ``adapted`` fixture: the demo points still come together, and the CD term on other
    pairs of the training states (the smoke network knows nothing beyond them) ends lower than
    FA alone leaves it (measured: trained 5.36, FA alone 5.49, with rehearsal 5.12)."""
    from ugm.data.pairs import PairConfig, PairDataset
    from ugm.learn.adapt import rehearsal_for

    trained, fa_alone, phase, _ = adapted
    ckpt = smoke_run[3]["ckpt"]
    settings = {"weight": 1.0, "negatives": "all", "data": None}
    phases, pairs = rehearsal_for(trained, settings, points=512, length=16, seed=0)
    assert [p.name for p in phases] == ["cd", "co"] and {p.weight for p in phases} == {1.0}
    assert pairs.kinds == ("deform", "object") and pairs.config.train_points == 512
    torch.manual_seed(0)
    out = tmp_path / "model.ckpt"
    record = {"task": "fold.test", "lr": 3e-5, "weight_decay": 0.0, "from": ckpt}
    adapt(trained, phase, out, adapted=record, steps=8, batch_size=2, rehearsal=(phases, pairs))
    rehearsed = Descriptor.load(out)
    logged = (tmp_path / "csv" / "version_0" / "metrics.csv").read_text().splitlines()[0]
    assert {"train/loss_fa", "train/loss_cd", "train/loss_co"} <= set(logged.split(","))

    config = PairConfig.from_dict({**trained.hparams["pairs"], "points": 512})
    other_pairs = PairDataset(smoke_shards.load("train"), config, length=16, kinds=("deform",),
                              seed=1, fixed=True)  # fmt: skip
    cd = {name: _cd_loss(d, other_pairs) for name, d in
          [("trained", trained), ("fa", fa_alone), ("rehearsed", rehearsed)]}  # fmt: skip
    assert cd["rehearsed"] < cd["fa"] - 0.1, cd
    loss_before, _ = _fa_terms(trained, phase)
    loss_after, _ = _fa_terms(rehearsed, phase)
    assert loss_after < 0.9 * loss_before

    with pytest.raises(ValueError, match=r"rehearsal\.weight must be a number >= 0"):
        rehearsal_for(trained, {**settings, "weight": -1}, points=None, length=4, seed=0)
    assert rehearsal_for(trained, {**settings, "weight": 0}, points=None, length=4, seed=0) is None
    empty = tmp_path / "empty"
    (empty / "train").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match=r"rehearsal\.data"):
        rehearsal_for(trained, {**settings, "data": str(empty)}, points=None, length=4, seed=0)

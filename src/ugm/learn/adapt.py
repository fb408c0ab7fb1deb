"""``ugm-adapt``: few-shot adaptation (FA) of a trained checkpoint to one task, after training.

    ugm-adapt ckpt=outputs/train/tops/<run>/model.ckpt task=fold strategy=thirds category=tops
    ugm-adapt ckpt=... task=unfold category=tops demo=PATH       # a set from ugm-demo shots=5

The task's demonstrations (``demo=PATH``, or the default 5-shot set, recorded in the simulator
if missing) drive a short Lightning fit of the checkpoint with the FA phase
(``ugm.learn.phases.FewShotAdaptation``: BatchNorm frozen, a small learning rate) and, with
``rehearsal.weight`` (5 by default), the checkpoint's own CD and CO terms on as many self-play
training pairs beside the demo pairs: FA alone moved the held-out task points away from their
places on every checkpoint measured (docs/benchmarks.md, issue 12). The run
directory gets the adapted checkpoint ``model.ckpt`` (for ``Descriptor.load`` and
``ugm-evaluate policy=ours ckpt=...``; its hyper-parameters are the trained ones plus
``adapted``: task, demo file, settings, source checkpoint), ``metrics.json`` (the task's points
on held-out garments before and after: ``before/...``, ``after/...``, ``oracle/...``),
``task_points.png``, the CSV log of the fit and an ``eval_adapt`` offline wandb run for
``ugm-report``.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from ugm._atomic import write_json
from ugm.learn.learner import CorrespondenceLearner

log = logging.getLogger("ugm.adapt")

__all__ = ["AdaptedLearner", "adapt", "rehearsal_for", "run_adapt"]

METHODS = ("before", "after")


class AdaptedLearner(CorrespondenceLearner):
    """A trained learner being adapted: the checkpoint's hyper-parameters (``trained``) kept
    as they were, ``adapted`` beside them (the task, the demo file and the FA settings, with
    the optimiser's ``lr`` and ``weight_decay``)."""

    def __init__(self, *, adapted: dict, **trained) -> None:
        super().__init__(**trained)

    def training_step(self, batch: dict, batch_idx: int):
        """``batch["fa"]``: demo pairs (the FA term); ``batch["rehearsal"]``, where rehearsal
        is on: as many self-play pairs (the CD and CO terms), each part its own forward."""
        terms = self.phase_terms(batch["fa"])
        if "rehearsal" in batch:
            terms |= self.phase_terms(batch["rehearsal"])
        return self.weighted_loss(terms)

    def configure_optimizers(self):
        adapted = self.hparams.adapted
        return torch.optim.Adam(
            self.parameters(), lr=adapted["lr"], weight_decay=adapted["weight_decay"]
        )


class _DemoAndSelfPlayPairs(torch.utils.data.Dataset):
    """Item i: ``{"fa": demo pair i}``, with ``"rehearsal"``: self-play pair i beside it."""

    def __init__(self, demo_pairs, rehearsal_pairs=None) -> None:
        self.demo_pairs, self.rehearsal_pairs = demo_pairs, rehearsal_pairs

    def __len__(self) -> int:
        return len(self.demo_pairs)

    def __getitem__(self, i: int) -> dict:
        item = {"fa": self.demo_pairs[i]}
        if self.rehearsal_pairs is not None:
            item["rehearsal"] = self.rehearsal_pairs[i]
        return item


def adapt(
    descriptor,
    phase,
    out: Path,
    *,
    adapted: dict,
    steps: int,
    batch_size: int,
    rehearsal: tuple[list, torch.utils.data.Dataset] | None = None,
    accelerator: str = "cpu",
    log_every_n_steps: int = 10,
) -> Path:
    """Fits ``descriptor``'s network with the FA ``phase`` for ``steps`` batches of
    ``batch_size`` demo pairs and writes the adapted checkpoint to ``out`` (atomically).

    Args:
        descriptor: the trained network (``Descriptor.load``), left as it is.
        phase: a ``FewShotAdaptation`` holding the demonstrations.
        adapted: what to record in the checkpoint's ``adapted`` hyper-parameter; needs ``lr``
            and ``weight_decay``.
        rehearsal: ``(phases, pairs)``: training phases (CD, CO) whose terms join FA's on as
            many self-play pairs a batch as demo pairs (``pairs``: a ``PairDataset`` of at
            least ``steps * batch_size`` items), so that what training learnt is kept where
            the demos do not look; None: FA alone.
    """
    import lightning as L

    if steps < 1 or batch_size < 1:
        raise ValueError(f"fa: need steps >= 1 and batch_size >= 1, got {steps}, {batch_size}")
    learner = AdaptedLearner(adapted=adapted, **descriptor.hparams)
    learner.model.load_state_dict(descriptor.model.state_dict())
    rehearsal_phases, rehearsal_pairs = rehearsal or ([], None)
    pairs = _DemoAndSelfPlayPairs(phase.pairs(length=steps * batch_size), rehearsal_pairs)
    loader = torch.utils.data.DataLoader(pairs, batch_size)
    trainer = L.Trainer(
        max_steps=steps,
        accelerator=accelerator,
        devices=1,
        precision="32",
        callbacks=[phase, *rehearsal_phases],
        logger=[L.pytorch.loggers.CSVLogger(out.parent, name="csv")],
        default_root_dir=out.parent,
        limit_val_batches=0,
        num_sanity_val_steps=0,
        enable_checkpointing=False,
        log_every_n_steps=min(log_every_n_steps, steps),
    )
    trainer.fit(learner, train_dataloaders=loader)
    tmp = out.with_name(f".{out.name}.tmp")
    trainer.save_checkpoint(tmp)
    os.replace(tmp, out)
    return out


def rehearsal_for(
    trained, settings: dict, *, points: int | None, length: int, seed: int
) -> tuple[list, torch.utils.data.Dataset] | None:
    """``adapt``'s rehearsal from ``conf/adapt.yaml``'s ``rehearsal`` settings (``weight``,
    ``negatives``, ``data``): the CD and CO phases ``trained`` was trained with, each at
    ``weight``, and ``length`` fresh training pairs of the self-play training split in
    ``data`` (None: the checkpoint's own), ``points`` points a cloud (None: as trained), drawn
    with the checkpoint's pair settings. None when ``weight`` is 0 (FA alone, as the paper)."""
    from ugm.data import Shard
    from ugm.data.pairs import PairConfig, PairDataset
    from ugm.learn.phases import PHASES

    weight = settings["weight"]
    if not isinstance(weight, (int, float)) or weight < 0:
        raise ValueError(f"rehearsal.weight must be a number >= 0, got {weight!r}")
    if weight == 0:
        return None
    trained_phases = trained.hparams.get("phases") or ["cd", "co"]
    names = [name for name in ("cd", "co") if name in trained_phases]
    if not names:
        raise ValueError(
            f"rehearsal.weight={weight}: the checkpoint was trained without CD and CO "
            f"(phases {trained_phases}), so there is nothing to rehearse; set rehearsal.weight=0"
        )
    phases = [PHASES[name](weight=weight, negatives=settings["negatives"]) for name in names]
    try:  # names the missing shards and rehearsal.data
        paths = trained.shard_paths("train", settings["data"], option="rehearsal.data")
    except FileNotFoundError as missing:
        raise FileNotFoundError(f"rehearsal: {missing}, or rehearsal.weight=0") from None
    pair_settings = dict(trained.hparams.get("pairs") or {})
    if points is not None:
        pair_settings["train_points"] = points
    pairs = PairDataset(
        [Shard.load(path) for path in paths],
        PairConfig.from_dict(pair_settings),
        length=length,
        kinds=tuple(phase.pair_kind for phase in phases),
        seed=seed,
    )
    return phases, pairs


def _warn_if_constant(descriptor, points, ckpt) -> None:
    """Warns when the network gives (nearly) one feature to every point of a demo cloud: with
    BatchNorm frozen, a few demos cannot undo that (the cure is more training)."""
    # the whole cloud through the network (it needs its centres[0] points), then <= ~500 rows
    features = descriptor.features(points)[:: max(1, len(points) // 500)]  # (<= ~500, D)
    similarity = float((features @ features.T).mean())
    if similarity > 0.99:
        log.warning(
            "%s gives nearly one feature to every point of a demo cloud (mean cosine similarity "
            "%.4f): its BatchNorm statistics or training are too short for adaptation to help",
            ckpt,
            similarity,
        )


def run_adapt(cfg: DictConfig, run_dir: Path, *, progress: bool = True) -> dict[str, float]:
    """``ugm-adapt``: adapts ``cfg.ckpt`` to the task and measures it; returns the metrics."""
    from ugm.data import Shard
    from ugm.learn.descriptor import Descriptor
    from ugm.learn.evaluate import log_eval_run
    from ugm.learn.phases import FewShotAdaptation
    from ugm.learn.task_points import evaluate_task_points, task_points_picture, task_points_table
    from ugm.tasks import configured
    from ugm.tasks.policies import OursPolicy

    device = cfg.device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    trained = Descriptor.load(cfg.ckpt)  # FileNotFoundError / ValueError name it
    category = cfg.category.name
    if trained.category != category:
        raise ValueError(f"ckpt {cfg.ckpt} was trained on {trained.category!r}, not {category!r}")
    if "adapted" in trained.hparams:
        was = trained.hparams["adapted"]
        raise ValueError(
            f"ckpt {cfg.ckpt} is already adapted (to {was['task']!r}): adapt the trained "
            f"checkpoint it came from, {was['from']}"
        )
    # FileNotFoundError names the missing shards or the setting to give
    shard_paths = trained.shard_paths(cfg.split, cfg.eval_data, option="eval_data")
    settings = OmegaConf.to_container(cfg.fa, resolve=True)
    steps, batch_size = settings.pop("steps"), settings.pop("batch_size")
    lr, weight_decay = settings.pop("lr"), settings.pop("weight_decay")
    # before the demos (which may be recorded in the simulator first): missing data fails now
    rehearsal_settings = OmegaConf.to_container(cfg.rehearsal, resolve=True)
    rehearsal = rehearsal_for(
        trained,
        rehearsal_settings,
        points=settings["points"],
        length=steps * batch_size,
        seed=cfg.seed,
    )
    task, name = configured.configured_task(cfg)
    demos = configured.demo_set(cfg, task, name)
    demo_file = str(cfg.demo or configured.demo_path(cfg, name, int(cfg.shots)))
    _warn_if_constant(trained, demos.demos[0].stages[0].points, cfg.ckpt)
    phase = FewShotAdaptation(demos=demos, seed=cfg.seed, **settings)
    adapted = {
        "task": name,
        "category": category,
        "demo": demo_file,
        "shots": len(demos.demos),
        "from": str(cfg.ckpt),
        "steps": steps,
        "batch_size": batch_size,
        "lr": lr,
        "weight_decay": weight_decay,
        "seed": cfg.seed,
        **settings,
        "rehearsal": rehearsal_settings,
    }
    log.info("adapting %s to %s with %d demos (%s)", cfg.ckpt, name, len(demos.demos), demo_file)
    model_path = adapt(
        trained,
        phase,
        run_dir / "model.ckpt",
        adapted=adapted,
        steps=steps,
        batch_size=batch_size,
        rehearsal=rehearsal,
        accelerator="gpu" if device.startswith("cuda") else "cpu",
    )
    policies = {
        "before": OursPolicy(cfg.ckpt, demos, device=device),
        "after": OursPolicy(model_path, demos, device=device),
    }
    shards = [Shard.load(path) for path in shard_paths]
    stages = task.stages(category)
    metrics, records = evaluate_task_points(policies, stages, shards, progress=progress)
    write_json(run_dir / "metrics.json", metrics)
    task_points_picture(records, stages, run_dir / "task_points.png", methods=METHODS)
    config = {
        "category": category,
        "task": name,
        "ckpt": str(model_path),
        "trained_ckpt": str(cfg.ckpt),
        "demo": demo_file,
        "shots": len(demos.demos),
        "ablation": trained.hparams.get("ablation", "full"),
        "split": cfg.split,
        "adapted": adapted,
    }
    if cfg.wandb_mode != "disabled":
        log_eval_run(
            metrics, directory=run_dir, config=config, mode=cfg.wandb_mode, job_type="eval_adapt"
        )
    log.info(
        "%s points on %d held-out %s states (%d queries), before and after adaptation:\n%s",
        name,
        len(records),
        cfg.split,
        metrics["queries"],
        task_points_table(metrics, stages, (*METHODS, "oracle")),
    )
    return metrics


def _adapt(cfg: DictConfig, run_dir: Path) -> None:
    run_adapt(cfg, run_dir)
    print(f"wrote {run_dir / 'model.ckpt'} and {run_dir / 'metrics.json'}")


def main() -> None:
    import ugm.tasks.cli  # noqa: F401  (the run directory's ugm_task_id resolver)
    from ugm import conf

    conf.run("adapt", _adapt)


if __name__ == "__main__":
    main()

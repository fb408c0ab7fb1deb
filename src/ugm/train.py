"""``ugm-train``: the pipeline for one category, driven by the Hydra config in ``ugm/conf/``.

    ugm-train category=tops experiment=paper        # on a GPU: the paper's scale
    ugm-train category=tops experiment=cpu          # 2 CPU cores, <= 20 minutes
    ugm-train category=dress experiment=smoke       # about a minute
    ugm-train category=tops '~phase.c2f'            # an ablation: w/o C2F

Stages, each cached by its config: garments, self-play data (simulator), correspondence
training (resumes from the last checkpoint of an unfinished run with the same config), and the
correspondence evaluation on held-out garments. The run directory gets the checkpoint
(``model.ckpt``), ``metrics.json``, ``correspondence.png``, ``garments.png`` and the logs
(wandb offline, CSV).
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

log = logging.getLogger("ugm.train")
PHASE_TITLES = {"cd": "CD", "co": "CO", "c2f": "C2F"}
"""The training phases; few-shot adaptation (FA) follows training, in ``ugm-adapt``."""


def ablation_name(phases: list[str]) -> str:
    """``"full"`` with every training phase, else ``"w/o CD"`` (etc.) for those left out.
    FA is not among them: its ablation is a checkpoint before and after ``ugm-adapt``."""
    missing = [PHASE_TITLES[p] for p in PHASE_TITLES if p not in phases]
    return "full" if not missing else "w/o " + "+".join(missing)


def run_key(cfg: DictConfig) -> str:
    """A hash of everything that shapes the trained model (not paths, devices or loggers)."""
    shaping = {
        k: OmegaConf.to_container(cfg[k], resolve=True)
        for k in ("category", "data", "model", "phase", "trainer")
    }
    shaping["trainer"] = {
        k: v
        for k, v in shaping["trainer"].items()
        if k not in ("accelerator", "devices", "strategy", "profiler", "progress_every_steps")
    }
    shaping["data"] = {k: v for k, v in shaping["data"].items() if k != "num_workers"}
    shaping["seed"] = cfg.seed
    return hashlib.sha1(json.dumps(shaping, sort_keys=True).encode()).hexdigest()[:12]


def resumable_checkpoint(run_dir: Path, key: str) -> Path | None:
    """The newest ``last.ckpt`` of an unfinished earlier run with the same key, if any: in
    another run directory beside ``run_dir`` (Hydra's are timestamped) or in ``run_dir`` itself
    (a run directory given with ``hydra.run.dir``, run again after it was cut off)."""
    found = []
    for other in run_dir.parent.glob("*/run_key.txt"):
        candidate = other.parent / "checkpoints" / "last.ckpt"
        if (
            other.read_text().strip() == key
            and candidate.is_file()
            and not (other.parent / "model.ckpt").is_file()
        ):
            found.append(candidate)
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def build_phases(cfg: DictConfig) -> list:
    from ugm.learn.phases import PHASES

    phases = []
    for name, settings in (cfg.phase or {}).items():
        if name == "fa":
            raise ValueError(
                "conf/phase names 'fa': few-shot adaptation runs after training, on a task's "
                "demonstrations: ugm-adapt ckpt=<model.ckpt> task=... (drop phase.fa)"
            )
        if name not in PHASES:
            raise ValueError(f"unknown phase {name!r} in conf/phase: valid are {list(PHASES)}")
        if settings is not None:
            phases.append(PHASES[name](**OmegaConf.to_container(settings, resolve=True)))
    if not phases:
        raise ValueError("conf/phase selects no training phase: nothing to train")
    return phases


PROFILERS = ("simple", "advanced", "pytorch")


def make_profiler(name: str | None, run_dir: Path):
    """Lightning's profiler ``name`` (``trainer.profiler``: simple, advanced or pytorch; None:
    off), writing where a training step's time goes to ``run_dir/fit-profile.txt``."""
    if name is None:
        return None
    if name not in PROFILERS:
        raise ValueError(f"trainer.profiler must be null or one of {PROFILERS}, got {name!r}")
    from lightning.pytorch import profilers

    kind = {
        "simple": profilers.SimpleProfiler,
        "advanced": profilers.AdvancedProfiler,
        "pytorch": profilers.PyTorchProfiler,
    }[name]
    return kind(dirpath=run_dir, filename="profile")


def make_progress_bar(every: int):
    """Lightning's Rich progress bar, refreshed every ``every`` training steps
    (``trainer.progress_every_steps``) and at each epoch's end. Each refresh reads the logged
    metrics, which on a GPU waits for the step to finish (a device sync): with ``every`` > 1
    the CPU may queue the next steps meanwhile."""
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"trainer.progress_every_steps must be an int >= 1, got {every!r}")
    from lightning.pytorch.callbacks import RichProgressBar

    class EveryStepsBar(RichProgressBar):
        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
            last = batch_idx + 1 == trainer.num_training_batches
            if (batch_idx + 1) % every == 0 or last:
                super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)

    return EveryStepsBar()


def make_loggers(cfg, run_dir: Path, *, ablation: str) -> list:
    """The run's Lightning loggers: CSV (``logger.csv``) and wandb in ``logger.wandb.mode``
    (offline by default; none when ``disabled``), both under ``run_dir``."""
    from lightning.pytorch.loggers import CSVLogger, WandbLogger

    loggers = [CSVLogger(run_dir, name="csv")] if cfg.logger.csv else []
    if cfg.logger.wandb.mode != "disabled":
        loggers.append(
            WandbLogger(
                project=cfg.logger.wandb.project,
                save_dir=str(run_dir),
                offline=cfg.logger.wandb.mode == "offline",
                # Lightning says offline through WANDB_MODE, which wandb reads only at its first
                # init in a process: after an evaluation's run in the same process it would ask
                # for a login. The mode given to wandb.init holds whatever ran before.
                mode=cfg.logger.wandb.mode,
                job_type="train",
                config={**OmegaConf.to_container(cfg, resolve=True), "ablation": ablation},
            )
        )
    return loggers


def run(cfg: DictConfig, run_dir: Path) -> dict:
    """Runs every stage; returns what each produced."""
    import lightning as L
    import torch

    from ugm.data import prepare_data
    from ugm.data.datamodule import SelfPlayDataModule
    from ugm.data.pairs import PairConfig
    from ugm.garments.cli import draw_grid
    from ugm.learn import CorrespondenceLearner
    from ugm.learn.evaluate import learning_curve_picture, report_correspondence

    if cfg.get("profile"):
        log.info("profile: %s (%s)", cfg.profile, cfg.get("profile_note", ""))
    elif not torch.cuda.is_available():
        log.warning("no GPU and no CPU profile: add experiment=cpu for a run that fits 2 cores")
    L.seed_everything(cfg.seed, workers=True)
    t = cfg.trainer
    # the settings checked before the self-play, so that a bad one fails at once
    pairs = PairConfig.from_dict(OmegaConf.to_container(cfg.data.pairs, resolve=True))
    phases = build_phases(cfg)
    phase_names = [p.name for p in phases]
    profiler = make_profiler(t.profiler, run_dir)
    progress_bar = make_progress_bar(t.progress_every_steps)
    garment_set, data = prepare_data(cfg)
    draw_grid(garment_set.load("train")[:9], run_dir / "garments.png")

    datamodule = SelfPlayDataModule(
        data,
        pairs,
        batch_size=cfg.data.batch_size,
        steps_per_epoch=t.steps_per_epoch,
        val_pairs=t.val_pairs,
        val_train_pairs=t.val_train_pairs,
        num_workers=cfg.data.num_workers,
        seed=cfg.seed,
    )
    learner = CorrespondenceLearner(
        model=OmegaConf.to_container(cfg.model, resolve=True),
        lr=t.lr,
        weight_decay=t.weight_decay,
        lr_schedule=t.lr_schedule,
        warmup_steps=t.warmup_steps,
        lr_floor=t.lr_floor,
        temperature=t.temperature,
        category=cfg.category.name,
        data=str(data.directory),
        shards={split: [path.name for path in paths] for split, paths in data.splits.items()},
        pairs=OmegaConf.to_container(cfg.data.pairs, resolve=True),
        phases=phase_names,
        ablation=ablation_name(phase_names),
    )
    key = run_key(cfg)
    # looked up before this run's key is written: a checkpoint left in run_dir by a run of
    # another config must not pass for this one's
    resume = resumable_checkpoint(run_dir, key) if cfg.resume == "auto" else cfg.resume
    (run_dir / "run_key.txt").write_text(key + "\n")
    if resume:
        log.info("resuming from %s", resume)
    loggers = make_loggers(cfg, run_dir, ablation=ablation_name(phase_names))
    checkpoints = L.pytorch.callbacks.ModelCheckpoint(
        dirpath=run_dir / "checkpoints",
        save_last=True,
        every_n_train_steps=t.checkpoint_every_steps,
    )
    trainer = L.Trainer(
        max_steps=t.max_steps,
        accelerator=t.accelerator,
        devices=t.devices,
        strategy=t.strategy,
        precision=t.precision,
        log_every_n_steps=t.log_every_n_steps,
        callbacks=[*phases, checkpoints, progress_bar],
        logger=loggers,
        default_root_dir=run_dir,
        num_sanity_val_steps=0,
        enable_progress_bar=True,
        profiler=profiler,
    )
    trainer.fit(learner, datamodule=datamodule, ckpt_path=resume)
    out = {"garment_set": str(garment_set.directory), "data": str(data.directory)}
    model_path = run_dir / "model.ckpt"
    trainer.save_checkpoint(model_path)  # every rank takes part; rank 0 writes
    if not trainer.is_global_zero:
        return out
    learning_curve_picture(learner.learning_curve, run_dir / "learning_curve.png")
    config = {
        "category": cfg.category.name,
        "ckpt": str(model_path),
        "phases": phase_names,
        "ablation": ablation_name(phase_names),
        "split": "test",
    }
    device = "cuda" if torch.cuda.is_available() else "cpu"
    metrics = report_correspondence(
        learner.model,
        data.load("test"),
        pairs,
        run_dir,
        n_pairs=t.eval_pairs,
        seed=cfg.seed,
        device=device,
        config=config,
        wandb_mode=cfg.logger.wandb.mode,
    )
    train_metrics = generalisation_gap(
        learner, datamodule.shards["train"], pairs, run_dir, cfg, device=device
    )
    picture = run_dir / "correspondence.png"
    return {
        **out,
        "ckpt": str(model_path),
        "metrics": metrics,
        "train_metrics": train_metrics,
        "picture": str(picture),
        "learning_curve": str(run_dir / "learning_curve.png"),
    }


def generalisation_gap(
    learner, shards: list, pairs, run_dir: Path, cfg: DictConfig, *, device: str
) -> dict:
    """The final measurement again on pairs of the *training* garments
    (``trainer.eval_train_pairs`` of them; 0 skips it), written to ``train_metrics.json`` and
    logged beside the test table: a network far better on its training garments than on new
    ones is short of data, not of training."""
    from ugm._atomic import write_json
    from ugm.learn.evaluate import evaluate_correspondence, metrics_table

    n_pairs = int(cfg.trainer.get("eval_train_pairs", 0) or 0)
    if n_pairs <= 0:
        return {}
    metrics = evaluate_correspondence(
        learner.model, shards, pairs, n_pairs=n_pairs, seed=cfg.seed, device=device
    )
    write_json(run_dir / "train_metrics.json", metrics)
    log.info(
        "correspondence on %d pairs of the training garments:\n%s", n_pairs, metrics_table(metrics)
    )
    return metrics


def _train(cfg: DictConfig, run_dir: Path) -> None:
    log.info("ugm-train %s, run directory %s", cfg.category.name, run_dir)
    run(cfg, run_dir)


def main() -> None:
    from ugm import conf

    conf.run("train", _train)


if __name__ == "__main__":
    main()

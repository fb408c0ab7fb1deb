"""What ``ugm-evaluate`` and ``ugm-demo`` build from their Hydra config: the task, its
simulator settings, the garments of a split, and demonstration sets at their default paths."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ugm.tasks.demos import MAX_SHOTS, DemoSet, draw_demos, record_demos
from ugm.tasks.initial import InitialOptions
from ugm.tasks.registry import load_task, task_id

log = logging.getLogger("ugm.tasks")

__all__ = [
    "configured_task",
    "demo_path",
    "demo_set",
    "episode_seed",
    "garments",
    "initial_options",
    "record_demo_set",
    "save_demo_set",
    "task_sim_config",
]


def episode_seed(seed: int, episode: int) -> int:
    """The seed of episode ``episode`` of an evaluation seeded ``seed``."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def configured_task(cfg: DictConfig):
    """The task ``task.name`` (+ ``strategy``) with ``task.params``, and its registered name."""
    name = task_id(cfg.task.name, cfg.get("strategy"))
    params = OmegaConf.to_container(cfg.task.get("params") or {}, resolve=True)
    task = load_task(name, **params)
    task.check_category(cfg.category.name)
    return task, name


def task_sim_config(cfg: DictConfig, task):
    """``cfg.sim`` as a ``SimConfig``; a task that needs a rack gets ``task.rack`` with any
    ``sim.rack`` settings over it."""
    from ugm.sim import SimConfig

    values = OmegaConf.to_container(cfg.sim, resolve=True)
    if task.needs_rack:
        rack = OmegaConf.to_container(cfg.task.get("rack") or {}, resolve=True)
        values["rack"] = {**rack, **(values.get("rack") or {})}
    return SimConfig.from_dict(values)


def initial_options(cfg: DictConfig) -> InitialOptions:
    return InitialOptions(**OmegaConf.to_container(cfg.initial, resolve=True))


def garments(cfg: DictConfig, split: str) -> list:
    """The garments of ``split`` of the category's garment set (made and cached if missing)."""
    from ugm.data import garment_set_from_config

    garment_set = garment_set_from_config(cfg, progress=False)
    out = garment_set.load(split)
    if not out:
        raise ValueError(f"the garment set has no {split} garments: set data.garments.{split}")
    return out


def demo_path(cfg: DictConfig, name: str, shots: int = 1) -> Path:
    """Where the demonstrations of task ``name`` are kept by default."""
    c = cfg.category
    file = f"{c.name}-{c.resolution}-gap{c.layer_gap:g}-{shots}shot.npz"
    return Path(cfg.paths.data_dir) / "demos" / name / file


def record_demo_set(
    cfg: DictConfig, task, name: str, *, shots: int = 1, init: str = "FLAT", seed: int = 0
) -> DemoSet:
    """Records ``shots`` demonstrations: demo ``i`` on training garment ``i``, the first from
    ``init``, the others from the task's initial-state kinds in turn."""
    if not 1 <= shots <= MAX_SHOTS:
        raise ValueError(f"shots must be in [1, {MAX_SHOTS}], got {shots}")
    train = garments(cfg, "train")
    if len(train) < shots:
        raise ValueError(f"shots={shots} needs data.garments.train >= {shots}")
    kinds = task.init_kinds
    return record_demos(
        task,
        train[:shots],
        inits=[init] + [kinds[(i - 1) % len(kinds)] for i in range(1, shots)],
        sim_config=task_sim_config(cfg, task),
        seeds=[episode_seed(seed, 1_000_000 + i) for i in range(shots)],
        observe_points=cfg.observe_points,
        initial_options=initial_options(cfg),
        cache_dir=Path(cfg.paths.data_dir) / "tasks",
        resolution=str(cfg.category.resolution),
    )


def demo_set(cfg: DictConfig, task, name: str) -> DemoSet:
    """The demonstrations at ``cfg.demo``, or else at the default path for ``cfg.shots`` demos
    (1 where the config has none), recorded there first (as ``ugm-demo`` does) if missing;
    checked against the task."""
    if cfg.get("demo"):
        demos = DemoSet.load(cfg.demo)
    else:
        shots = int(cfg.get("shots", 1))
        path = demo_path(cfg, name, shots)
        if not path.is_file():
            log.info("no demonstration at %s: recording %d (as ugm-demo does)", path, shots)
            save_demo_set(record_demo_set(cfg, task, name, shots=shots), path)
        demos = DemoSet.load(path)
    demos.check_for(task, cfg.category.name)
    return demos


def save_demo_set(demos: DemoSet, path: Path) -> Path:
    """Writes the set and its picture (``.png`` beside it)."""
    demos.save(path)
    draw_demos(demos, path.with_suffix(".png"))
    return path

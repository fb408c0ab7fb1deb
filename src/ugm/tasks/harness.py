"""The evaluation harness behind ``ugm-evaluate``: seeded episodes on held-out garments, batched
over simulator worlds, one JSON line per episode (an interrupted evaluation resumes), a summary
table, a JSON summary and an offline wandb run, and rollout GIFs of the first episodes.

Episode ``e`` runs on held-out garment ``e mod n`` from the initial state seeded by
``(seed, e)``, whatever the policy or batch. Batches are fixed runs of ``worlds`` episodes; a
batch whose episodes are all recorded is skipped on a rerun.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ugm._atomic import plain_json
from ugm._stats import wilson_interval
from ugm.tasks import configured
from ugm.tasks._io import write_json
from ugm.tasks.initial import InitialOptions, garment_key, make_initial_states
from ugm.tasks.policies import POLICIES, ablation_label, make_policy
from ugm.tasks.task import Episodes, Outcome

__all__ = ["evaluate", "read_episodes", "wilson_interval"]

log = logging.getLogger("ugm.evaluate")

EPISODES_FILE = "episodes.jsonl"
SUMMARY_FILE = "summary.json"
SETTINGS_FILE = "evaluation.json"


def read_episodes(path: Path) -> dict[int, dict]:
    """Episode records of a JSONL file by episode; a torn last line (a killed run) is dropped
    from the file so that appending goes on cleanly."""
    if not path.is_file():
        return {}
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    records, keep = {}, []
    for line in lines:
        try:
            record = json.loads(line) if line.endswith("\n") else None
        except json.JSONDecodeError:
            record = None
        if record is None:
            continue
        records[int(record["episode"])] = record
        keep.append(line)
    if len(keep) != len(lines):
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text("".join(keep))
        os.replace(tmp, path)
    return records


def evaluate(cfg: DictConfig, run_dir: str | os.PathLike, *, progress: bool = True) -> dict:
    """Runs (or resumes) the evaluation ``cfg`` describes (``conf/evaluate.yaml``) and returns
    its summary. Results go to ``run_dir``: ``episodes.jsonl``, ``summary.json``,
    ``evaluation.json`` (the settings), ``rollouts/*.gif`` and ``wandb/``.

    Raises:
        ValueError: bad settings (an unknown task, policy, category or initial state), or a
            ``run_dir`` holding results of different settings.
    """
    from tqdm import tqdm

    from ugm.sim import GarmentSim

    run_dir = Path(run_dir)
    task, name = configured.configured_task(cfg)
    category = cfg.category.name
    init = cfg.init
    if init not in task.init_kinds:
        raise ValueError(f"task {name!r} starts from init {list(task.init_kinds)}, not {init!r}")
    if cfg.policy not in POLICIES:
        raise ValueError(f"unknown policy {cfg.policy!r}: valid are {list(POLICIES)}")
    ablation = ablation_label(
        policy=cfg.policy, ckpt=cfg.get("ckpt"), label=cfg.get("ablation_label")
    )
    n_episodes, worlds = int(cfg.episodes), int(cfg.worlds)
    if n_episodes < 1 or worlds < 1:
        raise ValueError(f"episodes and worlds must be >= 1, got {n_episodes} and {worlds}")
    sim_config = configured.task_sim_config(cfg, task)
    options = configured.initial_options(cfg)
    from ugm.data import SPLITS

    split = cfg.get("split", "test")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    garments = configured.garments(cfg, split)
    settings = _settings(cfg, name, sim_config, options, ablation)

    run_dir.mkdir(parents=True, exist_ok=True)
    _check_settings(run_dir / SETTINGS_FILE, settings)
    episodes_file = run_dir / EPISODES_FILE
    done = read_episodes(episodes_file)
    policy = _policy(cfg, task, name)
    cache_dir = Path(cfg.paths.data_dir) / "tasks"
    todo_batches = [
        list(range(b, min(b + worlds, n_episodes)))
        for b in range(0, n_episodes, worlds)
        if any(e not in done for e in range(b, min(b + worlds, n_episodes)))
    ]
    if done:
        log.info("resuming %s: %d of %d episodes recorded", run_dir, len(done), n_episodes)
    bar = tqdm(
        total=n_episodes,
        initial=sum(e < n_episodes for e in done),
        desc=f"{name} {category} {cfg.policy} {init}",
        unit="episode",
        disable=not progress,
    )
    for batch in todo_batches:
        batch_garments = [garments[e % len(garments)] for e in batch]
        sim = GarmentSim(batch_garments, config=sim_config)
        episodes = Episodes(
            sim,
            category=category,
            seeds=[configured.episode_seed(cfg.seed, e) for e in batch],
            observe_points=cfg.observe_points,
            cache_dir=cache_dir,
        )
        outcomes = _run_batch(cfg, task, policy, episodes, init, options, batch, run_dir)
        with episodes_file.open("a") as f:
            for w, e in enumerate(batch):
                if e in done:
                    continue
                record = _record(e, episodes, w, outcomes[w])
                f.write(json.dumps(record, default=plain_json) + "\n")
                done[e] = json.loads(json.dumps(record, default=plain_json))
                bar.update(1)
            f.flush()
            os.fsync(f.fileno())
    bar.close()
    summary = _summarise(cfg, task, name, done, n_episodes, ablation)
    _report(cfg, task, summary, done, n_episodes, run_dir)
    return summary


def _run_batch(cfg, task, policy, episodes, init, options, batch, run_dir) -> list[Outcome]:
    """Initial states, the rollout and the judgement of one batch; whatever raises fails the
    batch's remaining episodes with the reason instead of stopping the evaluation."""
    from ugm.sim.demo import FrameRecorder, write_animation

    sim = episodes.sim
    try:
        make_initial_states(episodes, init, options=options, cache_dir=episodes.cache_dir)
    except Exception as err:
        log.exception("initial states of episodes %s failed", batch)
        for w in range(episodes.world_count):
            episodes.fail(w, f"initial state {init}: {type(err).__name__}: {err}")
    shown = [w for w, e in enumerate(batch) if e < cfg.gifs]
    recorder = FrameRecorder(sim, shown, every=cfg.gif_every)
    sim.frame_callbacks.append(recorder)
    try:
        task.rollout(episodes, policy)
        task.rest(episodes)
    except Exception as err:
        log.exception("rollout of episodes %s failed", batch)
        for w in np.flatnonzero(episodes.active):
            episodes.fail(int(w), f"rollout: {type(err).__name__}: {err}")
    finally:
        sim.frame_callbacks.remove(recorder)
    recorder.keep(sim)
    try:
        outcomes = task.judge(episodes)
    except Exception as err:
        log.exception("judging episodes %s failed", batch)
        outcomes = [Outcome(False, error=f"judge: {type(err).__name__}: {err}")] * len(batch)
    for w in shown:
        out = run_dir / "rollouts" / f"episode_{batch[w]:04d}.gif"
        try:
            write_animation(recorder.frames[w], sim.garments[w], out, rack=sim.config.rack)
        except Exception:
            log.exception("rollout animation %s failed", out)
    return outcomes


def _record(episode: int, episodes: Episodes, w: int, outcome: Outcome) -> dict:
    failure = episodes.failures[w] or outcome.error
    g = episodes.garments[w]
    return {
        "episode": episode,
        "seed": episodes.seeds[w],
        "garment": garment_key(g),
        "garment_seed": int(g.seed),
        "success": bool(outcome.success) and not failure,
        "failed": bool(failure),
        "reason": failure or outcome.reason,
        "metrics": {} if failure else outcome.metrics,
        "info": episodes.info[w],
    }


def _summarise(cfg, task, name: str, done: dict[int, dict], n_episodes: int, ablation: str) -> dict:
    records = [done[e] for e in range(n_episodes) if e in done]
    n = len(records)
    wins = sum(r["success"] for r in records)
    low, high = wilson_interval(wins, n)
    outcomes = [Outcome(r["success"], r["metrics"], r["reason"]) for r in records]
    return {
        "task": name,
        "strategy": cfg.get("strategy"),
        "category": cfg.category.name,
        "policy": cfg.policy,
        "init": cfg.init,
        "ablation": ablation,
        "episodes": n,
        "failed_episodes": sum(r["failed"] for r in records),
        "success_rate": wins / n if n else float("nan"),
        "success_ci_low": low,
        "success_ci_high": high,
        **task.summary(outcomes),
        "success_rule": task.success_rule(),
    }


def _report(cfg, task, summary: dict, done: dict, n_episodes: int, run_dir: Path) -> None:
    """Prints the summary table and the success rule, writes summary.json and logs the run to
    wandb (offline by default) once all episodes are recorded."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"ugm-evaluate  {run_dir}", show_header=False)
    table.add_column("what")
    table.add_column("value")
    for key in ("task", "category", "policy", "init", "ablation", "episodes", "failed_episodes"):
        table.add_row(key, str(summary[key]))
    table.add_row(
        "success rate [95% CI]",
        f"{summary['success_rate']:.3f} [{summary['success_ci_low']:.3f}, "
        f"{summary['success_ci_high']:.3f}]",
    )
    for key in task.summary_metrics:
        table.add_row(key, f"{summary[key]:.4f}")
    table.add_row("success rule", summary["success_rule"])
    console = Console()
    console.print(table)
    failed = [r for e, r in sorted(done.items()) if e < n_episodes and r["failed"]]
    for r in failed[:3]:
        console.print(f"episode {r['episode']} failed: {r['reason']}")
    complete = summary["episodes"] == n_episodes
    path = run_dir / SUMMARY_FILE
    before = json.loads(path.read_text()) if path.is_file() else {}
    logged = complete and before.get("wandb_logged") and before.get("episodes") == n_episodes
    wandb_on = cfg.logger.get("mode", "offline") != "disabled"  # disabled: no wandb run at all
    if complete and not logged and wandb_on:
        _log_wandb(cfg, summary, [done[e] for e in range(n_episodes)], run_dir)
    write_json(
        path,
        {
            **_json_safe(summary),
            "complete": complete,
            "wandb_logged": bool(logged) or (complete and wandb_on),
        },
    )


def _log_wandb(cfg, summary: dict, records: list[dict], run_dir: Path) -> None:
    import wandb

    mode = cfg.logger.get("mode", "offline")
    os.environ.setdefault("WANDB_SILENT", "true")
    run = wandb.init(
        mode=mode,
        dir=str(run_dir),
        project="ugm",
        job_type="evaluate",
        config={
            "task": cfg.task.name,
            "strategy": cfg.get("strategy"),
            "category": cfg.category.name,
            "policy": cfg.policy,
            "init": cfg.init,
            "episodes": summary["episodes"],
            "ckpt": cfg.get("ckpt"),
            "ablation": summary["ablation"],
            "mirror_ensemble": bool(cfg.get("mirror_ensemble", False)),
            "shots": _default_demo_shots(cfg),
            "task_id": summary["task"],
            "seed": cfg.seed,
            "resolution": str(cfg.category.resolution),
        },
    )
    for r in records:
        run.log({"episode": r["episode"], "success": float(r["success"]), **r["metrics"]})
    keys = {k: v for k, v in summary.items() if isinstance(v, int | float)}
    run.summary.update({k: v for k, v in keys.items() if not _is_nan(v)})
    run.summary["success_rule"] = summary["success_rule"]
    run.finish()


def _policy(cfg, task, name: str):
    demos = None
    if cfg.policy == "ours":
        if cfg.get("ckpt") is None:
            raise ValueError("policy=ours needs ckpt=PATH, a checkpoint written by ugm-train")
        demos = configured.demo_set(cfg, task, name)
    return make_policy(
        cfg.policy,
        seed=cfg.seed,
        ckpt=cfg.get("ckpt"),
        demos=demos,
        device=cfg.policy_device,
        mirror_ensemble=bool(cfg.get("mirror_ensemble", False)),
    )


def _settings(cfg, name: str, sim_config, options: InitialOptions, ablation: str) -> dict:
    """What the results depend on: a rerun with other values must not append to them."""
    from dataclasses import asdict

    shots = _default_demo_shots(cfg)
    return _json_safe(
        {
            "task": name,
            "task_params": OmegaConf.to_container(cfg.task, resolve=True),
            "category": OmegaConf.to_container(cfg.category, resolve=True),
            "garments": _garment_settings(cfg),
            "policy": cfg.policy,
            "init": cfg.init,
            "seed": cfg.seed,
            "ckpt": cfg.get("ckpt"),
            "demo": cfg.get("demo"),
            "ablation": ablation,
            # only when on, so results from before the setting existed keep their settings
            **({"mirror_ensemble": True} if cfg.get("mirror_ensemble", False) else {}),
            **({"shots": shots} if shots not in (None, 1) else {}),
            "observe_points": cfg.observe_points,
            "initial": asdict(options),
            "sim": asdict(sim_config),
        }
    )


def _default_demo_shots(cfg) -> int | None:
    """The demos policy=ours takes from the default file (``shots``); None with ``demo=PATH``
    (its own count) or another policy."""
    if cfg.policy != "ours" or cfg.get("demo"):
        return None
    return int(cfg.get("shots", 1))


def _garment_settings(cfg) -> dict:
    """The garment counts, and the garment source where one is set (results of procedural
    garments keep the settings they had before sources existed)."""
    garments = OmegaConf.to_container(cfg.data.garments, resolve=True)
    if garments.get("source") is None:
        garments.pop("source", None)
        garments.pop("source_split", None)
    split = cfg.get("split", "test")
    if split != "test":  # results on the test split keep the settings they had before
        garments["split"] = split
    return garments


def _check_settings(path: Path, settings: dict) -> None:
    if path.is_file():
        before = json.loads(path.read_text())
        changed = sorted(
            k for k in settings.keys() | before.keys() if settings.get(k) != before.get(k)
        )
        if changed:
            raise ValueError(
                f"{path.parent} holds results of other settings (changed: {changed}); "
                "choose another run directory (hydra.run.dir=...) or delete it"
            )
    else:
        write_json(path, settings)


def _json_safe(value):
    """``value`` with NaN as None, tuples as lists and numpy numbers as Python ones."""
    text = json.dumps(value, default=plain_json)
    return json.loads(text, parse_constant=lambda _: None)


def _is_nan(value) -> bool:
    return isinstance(value, float) and math.isnan(value)

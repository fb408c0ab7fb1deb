"""Console scripts of the task package.

ugm-tasks                          # installed tasks and the packages that register them
ugm-tasks fold.thirds unfold       # what those tasks are (imports only them)
ugm-demo task=fold strategy=thirds category=tops [shots=5]
ugm-evaluate task=unfold category=tops policy=oracle init=DROP episodes=100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf


def _task_id_resolver(name, strategy=None) -> str:
    """``${ugm_task_id:${task.name},${strategy}}`` in run directories (no checks here)."""
    return f"{name}.{strategy}" if name == "fold" and strategy else str(name)


def _source_tag_resolver(source=None, split="test") -> str:
    """``${ugm_source_tag:${data.garments.source},${data.garments.source_split}}``: empty for
    procedural garments, ``+<directory name>-<split>`` when a garment directory stands in for a
    split, so evaluations on imported garments get their own run (and resume) directory."""
    return f"+{Path(str(source)).name}-{split}" if source else ""


def _split_tag_resolver(split="test") -> str:
    """``${ugm_split_tag:${split}}``: empty for the test split, ``-<split>`` otherwise, so an
    evaluation on the val split never resumes (or overwrites) the test split's results."""
    return "" if str(split) == "test" else f"-{split}"


def _ours_tag_resolver(policy="oracle", mirror_ensemble=False, shots=1, demo=None) -> str:
    """``${ugm_ours_tag:${policy},${mirror_ensemble},${shots},${demo}}``: for policy=ours,
    ``+mirror`` with the test-time mirror ensemble and ``+<n>shot`` for the default demo file of
    ``n`` > 1 demos (``ours_variant_tag``), so those results get their own run (and resume)
    directory."""
    if str(policy) != "ours":
        return ""
    from ugm.tasks.policies import ours_variant_tag

    return ours_variant_tag(
        mirror_ensemble=str(mirror_ensemble).lower() == "true",
        shots=int(shots) if demo in (None, "None", "null") else None,
    )


def _label_tag_resolver(policy="oracle", ckpt=None, label=None) -> str:
    """``${ugm_label_tag:${policy},${ckpt},${ablation_label}}``: the evaluation's ablation
    (``ablation_label``: given, or the checkpoint's) as one directory name (``w/o FA`` ->
    ``wo_FA``), so that each variant's results get their own run (and resume) directory. A
    label that does not fit (or a checkpoint that cannot be read) is left to ``evaluate``, whose
    error names it: here it only names the directory."""
    from ugm.tasks.policies import ablation_label

    try:
        label = ablation_label(policy=str(policy), ckpt=ckpt, label=label)
    except (ValueError, OSError):
        label = label or "full"
    return str(label).replace("/", "").replace(" ", "_")


OmegaConf.register_new_resolver("ugm_task_id", _task_id_resolver, replace=True)
OmegaConf.register_new_resolver("ugm_source_tag", _source_tag_resolver, replace=True)
OmegaConf.register_new_resolver("ugm_split_tag", _split_tag_resolver, replace=True)
OmegaConf.register_new_resolver("ugm_ours_tag", _ours_tag_resolver, replace=True)
OmegaConf.register_new_resolver("ugm_label_tag", _label_tag_resolver, replace=True)


def tasks_main(argv: list[str] | None = None) -> int:
    """``ugm-tasks``: list the installed tasks, or describe the named ones."""
    from ugm.tasks.registry import installed_tasks, load_task

    parser = argparse.ArgumentParser(
        prog="ugm-tasks", description="Tasks installed in the entry-point group ugm.tasks."
    )
    parser.add_argument("names", nargs="*", help="describe these tasks (imports their modules)")
    args = parser.parse_args(argv)
    try:
        entries = installed_tasks()
        if not args.names:
            width = max((len(n) for n in entries), default=4)
            print(f"{'task':<{width}}  package (version)  object")
            for e in entries.values():
                print(f"{e.name:<{width}}  {e.package} ({e.version})  {e.value}")
            return 0
        for name in args.names:
            task = load_task(name)
            entry = entries[name]
            print(f"{name}  [{entry.package} {entry.version}, {entry.value}]")
            print(f"  {task.description}")
            print(f"  categories: {', '.join(task.categories)}")
            print(f"  initial states: {', '.join(task.init_kinds)}")
            for category in task.categories:
                for stage in task.stages(category):
                    points = ", ".join(
                        k if v == k else f"{k} = {v}" for k, v in stage.points.items()
                    )
                    print(f"  {category} {stage.name}: {points}")
            print(f"  {task.success_rule()}")
    except (ValueError, TypeError) as err:
        print(f"ugm-tasks: {err}", file=sys.stderr)
        return 2
    return 0


def _evaluate(cfg: DictConfig, run_dir: Path) -> None:
    from ugm.tasks.harness import evaluate

    evaluate(cfg, run_dir)


def _demo(cfg: DictConfig, run_dir: Path) -> None:
    path = record(cfg)
    print(f"wrote {path} and {path.with_suffix('.png')}")


def evaluate_main() -> None:
    """``ugm-evaluate`` (Hydra: ``ugm/conf/evaluate.yaml``)."""
    from ugm import conf

    conf.run("evaluate", _evaluate)


def demo_main() -> None:
    """``ugm-demo`` (Hydra: ``ugm/conf/demo.yaml``)."""
    from ugm import conf

    conf.run("demo", _demo)


def record(cfg: DictConfig) -> Path:
    """Records the demonstration set ``cfg`` (``ugm/conf/demo.yaml``) describes; returns its path.

    Demo ``i`` is on training garment ``i``: the first from initial state ``init``, the others
    from the task's own initial-state kinds in turn."""
    from ugm.tasks import configured

    task, name = configured.configured_task(cfg)
    shots = int(cfg.shots)
    demos = configured.record_demo_set(cfg, task, name, shots=shots, init=cfg.init, seed=cfg.seed)
    path = Path(cfg.out) if cfg.get("out") else configured.demo_path(cfg, name, shots)
    return configured.save_demo_set(demos, path)

"""``ugm-act`` (Hydra: ``ugm/conf/act.yaml``): a point cloud in, ``actions.json`` and
``actions.png`` out.

    ugm-act cloud=scan.ply task=fold strategy=thirds ckpt=PATH [demo=PATH] [camera=extrinsics.json]
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

import ugm.tasks.cli  # noqa: F401  (registers the run-directory resolver ugm_task_id)


def actor_from_config(cfg: DictConfig):
    """The :class:`ugm.act.Actor` ``cfg`` (``ugm/conf/act.yaml``) describes: its task, the
    demonstrations (recorded in the simulator first if ``demo`` is unset and none are at
    ugm-demo's path) and the checkpoint.

    Raises:
        ValueError: bad settings (unknown task or category, a demo of another task, ...).
    """
    from ugm.act import Actor, GarmentOptions, PlaneOptions
    from ugm.tasks import configured, make_policy

    task, name = configured.configured_task(cfg)
    demos = configured.demo_set(cfg, task, name)
    policy = make_policy(
        "ours",
        ckpt=cfg.ckpt,
        demos=demos,
        device=cfg.policy_device,
        mirror_ensemble=bool(cfg.get("mirror_ensemble", False)),
    )
    plane = OmegaConf.to_container(cfg.plane, resolve=True)
    return Actor(
        policy,
        task,
        category=cfg.category.name,
        sim_config=configured.task_sim_config(cfg, task),
        points=int(cfg.observe_points),
        seed=int(cfg.seed),
        plane=PlaneOptions(**plane, seed=int(cfg.seed)),
        garment=GarmentOptions(**OmegaConf.to_container(cfg.garment, resolve=True)),
    )


def act(cfg: DictConfig, out_dir: str | Path):
    """Runs ``ugm-act`` on ``cfg``; returns the :class:`ugm.act.Actions` and the paths of
    ``actions.json`` and ``actions.png`` (in ``cfg.out`` or ``out_dir``).

    Raises:
        FileNotFoundError: the cloud, the checkpoint or the camera file does not exist (checked
            before any demonstration is recorded).
    """
    for key in ("cloud", "ckpt", "camera"):
        if cfg.get(key) and not Path(cfg[key]).is_file():
            raise FileNotFoundError(f"{key}={cfg[key]}: no such file")
    actor = actor_from_config(cfg)
    actions = actor.act(cfg.cloud, camera=cfg.get("camera"), units=cfg.units, stage=cfg.stage)
    out = Path(cfg.out) if cfg.get("out") else Path(out_dir)
    path, picture = actor.save(actions, out)
    return actions, path, picture


def _act(cfg: DictConfig, run_dir: Path) -> None:
    actions, path, picture = act(cfg, run_dir)
    for stage in actions.stages:
        chosen = ", ".join(
            f"{n} {stage.points[i].round(3).tolist()} ({stage.scores[i]:.2f})"
            for i, n in enumerate(stage.point_names)
        )
        print(f"{stage.name}: {stage.primitive.name}: {chosen}")
    print(f"wrote {path} and {picture}")


def main() -> None:
    from ugm import conf

    conf.run("act", _act)  # CloudError is a ValueError


if __name__ == "__main__":
    main()

"""Correspondence quality on held-out garments, beside two references, and Figure-5 pictures.

    ugm-eval-corr ckpt=outputs/train/tops/<run>/model.ckpt [pairs=200]

Methods: ``ours`` (the checkpoint), ``untrained`` (the same network, freshly initialised),
``geometric`` (nearest neighbour after centring and scaling both clouds) and ``nearest``
(nearest neighbour in raw metric coordinates). Pair kinds: ``deform`` (one garment, two
states), ``object`` (skeleton points of two garments) and ``object_dense`` (any point of a
cross-object pair, its truth through the template frame); ``deform`` also in its two parts,
``deform_from_flat`` (one cloud is the flat state) and ``deform_moved`` (two moved states).
Error: distance from the predicted to the true match on the target garment's flat state; mean
and median.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from ugm._atomic import write_json
from ugm.data.pairs import PairConfig, PairDataset
from ugm.learn.correspondence import BASELINES, GROUPS, batch_errors, ratio_interval, summarize
from ugm.models import MirrorEnsemble, PointNet2

log = logging.getLogger("ugm.learn")
METHODS = ("ours", "untrained", *BASELINES)
KINDS = ("deform", "deform_from_flat", "deform_moved", "object", "object_dense", "all")
DENSE_QUERIES = 64  # dense cross-object queries per pair


@torch.no_grad()
def evaluate_correspondence(
    model: PointNet2 | MirrorEnsemble,
    shards: list,
    pairs: PairConfig,
    *,
    n_pairs: int = 200,
    batch_size: int = 8,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> dict[str, float]:
    """Mean and median error (cm) and accuracy within 2 / 5 cm of every method on fixed random
    pairs; ours is ``model``, the network or a :class:`ugm.models.MirrorEnsemble` of it
    (``Descriptor.network``), untrained a fresh network of the same layout.

    Returns:
        ``{"<method>/<kind>/mean_error_cm": ..., "<method>/<kind>/median_error_cm": ...,
        "<method>/<kind>/acc_2cm": ..., "<method>/<kind>/acc_5cm": ...,
        "<method>/<kind>/queries": ...}`` for kinds ``deform`` (and those of its two parts,
        ``deform_from_flat`` and ``deform_moved``, that have pairs), ``object`` and
        ``object_dense`` (when there are two garments or more) and ``all``; beside them each
        method's mean error over geometric's on the same queries with its 95% interval over
        the garments (``"<method>/<kind>/vs_geometric"``, ``..._low``, ``..._high``, see
        :func:`ugm.learn.correspondence.ratio_interval`) and ``"<kind>/garments"``, the
        garments the kind's queries fall on.
    """
    kinds = ("deform", "object") if len(shards) >= 2 else ("deform",)
    dataset = PairDataset(shards, pairs, length=n_pairs, kinds=kinds, seed=seed, fixed=True)
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size)
    torch.manual_seed(seed)
    untrained = PointNet2(**_model_kwargs(model)).to(device).eval()
    nets = {"ours": model.to(device).eval(), "untrained": untrained}
    found: dict[str, list] = {m: [] for m in METHODS}
    garments = []  # (Q,) per batch: each query's target garment
    generator = torch.Generator().manual_seed(seed)
    for batch in loader:
        batch = {k: v.to(device) for k, v in batch.items()}
        clouds = torch.cat([batch["points_a"], batch["points_b"]])  # (2B, N, 3)
        features = {name: net(clouds).chunk(2) for name, net in nets.items()}
        per_method, garment = batch_errors(
            batch, features, dense_queries=DENSE_QUERIES, generator=generator
        )
        for name, found_errors in per_method.items():
            found[name].append(found_errors)
        garments.append(garment.cpu())
    garments = torch.cat(garments).numpy()
    # every method answers the same queries: one label (Q,) and garment (Q,) per query
    query_kinds = torch.cat([k for _, k in found["geometric"]]).cpu().numpy()
    metrics, errors = {}, {}
    for name, parts in found.items():
        errors[name] = torch.cat([e for e, _ in parts]).float().cpu().numpy()  # (Q,) m
        metrics.update(summarize(errors[name], query_kinds, prefix=f"{name}/"))
    for kind, labels in GROUPS.items():  # every method against geometry, garments resampled
        keep = np.isin(query_kinds, labels)
        if not keep.any():
            continue
        metrics[f"{kind}/garments"] = len(np.unique(garments[keep]))
        for name in (m for m in METHODS if m != "geometric"):
            ratio, low, high = ratio_interval(
                errors[name][keep], errors["geometric"][keep], garments[keep], seed=seed
            )
            key = f"{name}/{kind}/vs_geometric"
            metrics[key], metrics[key + "_low"], metrics[key + "_high"] = ratio, low, high
    return metrics


def _model_kwargs(model: PointNet2 | MirrorEnsemble) -> dict:
    """The layout of ``model``'s network (a mirror ensemble's: its network's)."""
    if isinstance(model, MirrorEnsemble):
        model = model.model
    return {
        "centres": model.centres,
        "radii": model.radii,
        "neighbours": model.neighbours,
        "feature_dim": model.feature_dim,
        "width": model.width,
        "frame": model.frame,
    }


def metrics_table(metrics: dict[str, float]) -> str:
    """The metrics as a small Markdown table (method x pair kind)."""
    lines = [
        "| method | pairs | mean error (cm) | median (cm) | within 2 cm | within 5 cm "
        "| x geometric [95% over garments] |",
        "|---|---|---|---|---|---|---|",
    ]
    for method in METHODS:
        for kind in KINDS:
            key = f"{method}/{kind}"
            if f"{key}/mean_error_cm" in metrics:
                ratio = (
                    f"{metrics[key + '/vs_geometric']:.2f} [{metrics[key + '/vs_geometric_low']:.2f}, "
                    f"{metrics[key + '/vs_geometric_high']:.2f}] of {metrics[kind + '/garments']}"
                    if f"{key}/vs_geometric" in metrics
                    else ""
                )
                lines.append(
                    f"| {method} | {kind} | {metrics[key + '/mean_error_cm']:.2f} | "
                    f"{metrics[key + '/median_error_cm']:.2f} | "
                    f"{100 * metrics[key + '/acc_2cm']:.0f}% | {100 * metrics[key + '/acc_5cm']:.0f}% "
                    f"| {ratio} |"
                )
    return "\n".join(lines)


@torch.no_grad()
def correspondence_picture(
    model: PointNet2 | MirrorEnsemble,
    shards: list,
    path: str | os.PathLike,
    *,
    n_points: int,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> Path:
    """The paper's Figure 5: the first garment, flat, coloured by its template coordinates; then
    other garments and states, each point coloured by its best match on the first."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ugm.data.pairs import view
    from ugm.garments import template_colors

    rng = np.random.default_rng(seed)
    query = view(shards[0], 0, n_points, rng)
    template = shards[0].interpolate(shards[0].garment.template, 0, query.index)  # (N, 3)
    colours = template_colors(template)  # (N, 3)
    targets = []
    for shard in shards[: min(len(shards), 4)]:
        states = [s for s in range(shard.num_states) if shard is not shards[0] or s > 0]
        if states:
            targets.append(view(shard, int(rng.choice(states)), n_points, rng))
    model = model.to(device).eval()
    q_features = model(torch.as_tensor(query.points[None], device=device))[0]  # (N, D)
    fig, axes = plt.subplots(1, 1 + len(targets), figsize=(3.2 * (1 + len(targets)), 3.4))
    axes = np.atleast_1d(axes)
    axes[0].scatter(query.points[:, 0], query.points[:, 1], c=colours, s=1)
    axes[0].set_title("query (flat)")
    for ax, target in zip(axes[1:], targets, strict=True):
        t_features = model(torch.as_tensor(target.points[None], device=device))[0]
        best = (t_features @ q_features.T).argmax(-1).cpu().numpy()  # (N,) into the query
        order = np.argsort(target.points[:, 2])  # draw the top layer last
        ax.scatter(target.points[order, 0], target.points[order, 1], c=colours[best[order]], s=1)
        ax.set_title(f"garment {target.shard.garment.seed}, state {target.state}")
    for ax in axes:
        ax.set_aspect("equal")
        ax.axis("off")
    return _save_figure(fig, path)


def _save_figure(fig, path: str | os.PathLike) -> Path:
    """Writes ``fig`` to ``path`` (PNG, parents made) and closes it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def learning_curve_picture(curve: list[dict], path: str | os.PathLike) -> Path | None:
    """Held-out (validation) mean error against training step, the network beside the
    baselines, and the network on its training garments where measured (``train/ours/...``
    points), one panel per pair kind; None (nothing drawn) without validation points."""
    if not curve:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [k for k in ("deform", "object") if f"ours/{k}/mean_error_cm" in curve[-1]]
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.5 * len(kinds), 3.4), squeeze=False)
    steps = [point["step"] for point in curve]
    for ax, kind in zip(axes[0], kinds, strict=True):
        # markers on every line: a short run has one validation point, which a bare line hides
        for method, style in (("ours", "-o"), ("geometric", "--s"), ("nearest", ":^")):
            key = f"{method}/{kind}/mean_error_cm"
            ax.plot(steps, [point.get(key, np.nan) for point in curve], style, label=method)
        key = f"train/ours/{kind}/mean_error_cm"  # the gap between garments seen and new ones
        if any(key in point for point in curve):
            values = [point.get(key, np.nan) for point in curve]
            ax.plot(steps, values, "-.o", color="C0", alpha=0.5, label="ours, training garments")
        ax.set_title(f"{kind} pairs (validation)")
        ax.set_xlabel("training step")
        ax.set_ylabel("mean error (cm)")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend()
    return _save_figure(fig, path)


def log_eval_run(
    metrics: dict,
    *,
    directory: Path,
    config: dict,
    mode: str = "offline",
    job_type: str = "eval_corr",
) -> None:
    """Logs the metrics as a wandb run of ``job_type`` (``eval_corr``; ``eval_adapt`` for
    ``ugm-adapt``), offline by default."""
    import wandb

    run = wandb.init(
        project="ugm",
        job_type=job_type,
        dir=str(directory),
        config=config,
        mode=mode,
        reinit="finish_previous",
    )
    for key, value in metrics.items():
        run.summary[key] = value
    run.finish()


def report_correspondence(
    model: PointNet2 | MirrorEnsemble,
    shards: list,
    pairs: PairConfig,
    out_dir: Path,
    *,
    n_pairs: int,
    seed: int,
    device,
    config: dict,
    wandb_mode: str = "offline",
) -> dict[str, float]:
    """Evaluates ``model`` (as :func:`evaluate_correspondence`) on ``shards`` and writes what a
    person reads: ``metrics.json``, ``correspondence.png``, an ``eval_corr`` wandb run (unless
    ``wandb_mode`` is disabled) and the metrics table in the log. Shared by ``ugm-train`` and
    ``ugm-eval-corr``."""
    metrics = evaluate_correspondence(
        model,
        shards,
        pairs,
        n_pairs=n_pairs,
        seed=seed,
        device=device,
    )
    write_json(out_dir / "metrics.json", metrics)
    correspondence_picture(
        model, shards, out_dir / "correspondence.png", n_points=pairs.points, device=device
    )
    if wandb_mode != "disabled":
        log_eval_run(metrics, directory=out_dir, config=config, mode=wandb_mode)
    log.info(
        "correspondence on %d held-out %s pairs (%s):\n%s",
        n_pairs,
        config.get("split", "test"),
        config.get("ablation", "full"),
        metrics_table(metrics),
    )
    return metrics


def run_eval(cfg: DictConfig, out_dir: Path) -> dict:
    """``ugm-eval-corr``: evaluate ``cfg.ckpt`` on its held-out garments."""
    from ugm.data import Shard
    from ugm.learn.descriptor import Descriptor

    descriptor = Descriptor.load(  # FileNotFoundError names it
        cfg.ckpt, device=cfg.device, mirror_ensemble=bool(cfg.mirror_ensemble)
    )
    hparams = descriptor.hparams
    paths = descriptor.shard_paths(cfg.split, cfg.selfplay_dir)  # FileNotFoundError names it
    config = {
        "category": descriptor.category,
        "ckpt": str(cfg.ckpt),
        "phases": list(hparams.get("phases") or []),
        "ablation": hparams.get("ablation", "full"),
        "split": cfg.split,
        "mirror_ensemble": bool(cfg.mirror_ensemble),
    }
    return report_correspondence(
        descriptor.network,
        [Shard.load(path) for path in paths],
        PairConfig.from_dict(hparams.get("pairs") or {}),
        out_dir,
        n_pairs=cfg.pairs,
        seed=cfg.seed,
        device=cfg.device,
        config=config,
        wandb_mode=cfg.wandb_mode,
    )


def main() -> None:
    from ugm import conf

    conf.run("eval_corr", run_eval)


if __name__ == "__main__":
    main()

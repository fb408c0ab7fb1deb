"""``make bench-train`` (``python -m ugm.models.bench``): correspondence-network speed.

Times, on one device, the training step of the paper's batch (``--pairs`` garment pairs, two
clouds each, ``--positives`` correspondences per pair, ``--negatives`` per correspondence):
PointNet2 forward on all clouds, InfoNCE, backward, Adam step. Also times farthest point
sampling and ball query at the first level, and the query latency of a trained model at use:
features of one ``--query-points`` cloud plus matching ``--positives`` demonstration features
against it (largest cosine similarity). Clouds are random garment-like sheets (~0.6 m wide,
crumpled by random folds and bumps, 2 mm noise); speed does not depend on what they show.

    python -m ugm.models.bench --device cuda:0 --json outputs/bench-train.json
    python -m ugm.models.bench --device cpu                     # small defaults, < 1 minute
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import torch
from tqdm import tqdm

from ugm.learn import info_nce
from ugm.models import (
    PointNet2,
    ball_query,
    farthest_point_sample,
    match_features,
    triton_available,
)
from ugm.models._src.sampling import _gather


def garment_like_clouds(count: int, points: int, *, generator: torch.Generator) -> torch.Tensor:
    """(count, points, 3) float32 clouds, m: a 0.6 x 0.7 m sheet with random soft folds and
    bumps up to a few cm high, 2 mm noise, turned about z and shifted on the table."""

    def uniform(low: float, high: float, *shape: int) -> torch.Tensor:
        return low + (high - low) * torch.rand(count, *shape, generator=generator)

    u, v = uniform(-0.3, 0.3, points), uniform(-0.35, 0.35, points)  # (C, P) each
    z = torch.zeros(count, points)
    for _ in range(4):  # folds: ridges across the sheet in random directions
        angle = uniform(0.0, math.tau, 1)
        across = u * torch.cos(angle) + v * torch.sin(angle)  # (C, P)
        ridge = (across - uniform(-0.2, 0.2, 1)) / uniform(0.02, 0.12, 1)
        z = z + uniform(0.0, 0.06, 1) * torch.exp(-(ridge**2))
    for _ in range(3):  # bumps
        du, dv = u - uniform(-0.25, 0.25, 1), v - uniform(-0.25, 0.25, 1)
        z = z + uniform(0.0, 0.04, 1) * torch.exp(-(du**2 + dv**2) / 0.01)
    turn = uniform(0.0, math.tau, 1)
    x = u * torch.cos(turn) - v * torch.sin(turn) + uniform(-0.2, 0.2, 1)
    y = u * torch.sin(turn) + v * torch.cos(turn) + uniform(-0.2, 0.2, 1)
    cloud = torch.stack([x, y, z], dim=-1)  # (C, P, 3)
    return cloud + 0.002 * torch.randn(cloud.shape, generator=generator)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _timed(fn, *, device: torch.device, calls: int) -> float:
    """Seconds per call of fn(), after one warm-up call."""
    fn()
    _sync(device)
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    _sync(device)
    return (time.perf_counter() - start) / calls


def bench(
    *,
    device: str,
    pairs: int,
    points: int,
    positives: int,
    negatives: int,
    steps: int,
    amp: str,
    query_points: int,
    seed: int = 0,
) -> dict:
    dev = torch.device(device)
    g = torch.Generator().manual_seed(seed)
    model = PointNet2().to(dev)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-5)
    clouds = garment_like_clouds(2 * pairs, points, generator=g).to(dev)  # (2P, N, 3)

    def autocast():
        if amp == "none":
            return contextlib.nullcontext()
        return torch.autocast(dev.type, dtype=torch.bfloat16)

    def train_step() -> float:
        query_index = torch.randint(points, (pairs, positives), device=dev)  # in cloud A
        positive_index = torch.randint(points, (pairs, positives), device=dev)  # in cloud B
        negative_index = torch.randint(points, (pairs, positives, negatives), device=dev)
        with autocast():
            features = model(clouds)  # (2P, N, D)
            first, second = features[0::2], features[1::2]  # (P, N, D) each
            loss = info_nce(
                _gather(first, query_index).flatten(0, 1),  # (P * positives, D)
                _gather(second, positive_index).flatten(0, 1),
                _gather(second, negative_index).flatten(0, 1),  # (P * positives, M, D)
            )
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        return loss.detach()

    model.train()
    for _ in range(2):  # warm-up: kernels compiled, allocator and cuDNN settled
        train_step()
    _sync(dev)
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)
    start = time.perf_counter()
    for _ in tqdm(range(steps), desc="train steps", leave=False):
        loss = train_step()
    _sync(dev)
    step_seconds = (time.perf_counter() - start) / steps
    peak = torch.cuda.max_memory_allocated(dev) if dev.type == "cuda" else None

    # first-level sampling and grouping on the training batch
    xyz, _ = model.input_frame(clouds)
    calls = 10 if dev.type == "cuda" else 2
    fps_seconds = _timed(
        lambda: farthest_point_sample(xyz, model.centres[0]), device=dev, calls=calls
    )
    centres = _gather(xyz, farthest_point_sample(xyz, model.centres[0]))  # (2P, S, 3)
    ball_seconds = _timed(
        lambda: ball_query(xyz, centres, model.radii[0], model.neighbours[0]),
        device=dev,
        calls=calls,
    )

    # query: features of one observation, then the demonstration points' best matches
    model.eval()
    observation = garment_like_clouds(2, query_points, generator=g).to(dev)  # demo + new cloud
    with torch.inference_mode(), autocast():
        demo = model(observation[:1])[0, torch.randperm(query_points, generator=g)[:positives]]

        def query():
            return match_features(demo, model(observation[1:])[0])

        query_seconds = _timed(query, device=dev, calls=10 if dev.type == "cuda" else 3)

    return {
        "device": torch.cuda.get_device_name(dev)
        if dev.type == "cuda"
        else platform.processor() or platform.machine(),
        "torch_threads": torch.get_num_threads(),
        "pairs": pairs,
        "clouds": 2 * pairs,
        "points": points,
        "positives": positives,
        "negatives": negatives,
        "amp": amp,
        "sampling_backend": "triton" if dev.type == "cuda" and triton_available() else "torch",
        "steps": steps,
        "it_per_s": 1.0 / step_seconds,
        "step_ms": 1000 * step_seconds,
        "final_loss": float(loss),
        "peak_gpu_memory_gib": None if peak is None else peak / 2**30,
        "fps_ms": 1000 * fps_seconds,
        "ball_query_ms": 1000 * ball_seconds,
        "query_points": query_points,
        "query_ms": 1000 * query_seconds,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m ugm.models.bench", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    parser.add_argument(
        "--pairs", type=int, default=None, help="garment pairs per batch (GPU 32, CPU 2)"
    )
    parser.add_argument(
        "--points", type=int, default=None, help="points per training cloud (GPU 10000, CPU 2048)"
    )
    parser.add_argument("--positives", type=int, default=20)
    parser.add_argument("--negatives", type=int, default=150)
    parser.add_argument("--steps", type=int, default=None, help="timed steps (GPU 20, CPU 5)")
    parser.add_argument("--amp", choices=("bf16", "none"), default=None, help="GPU bf16, CPU none")
    parser.add_argument("--query-points", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--json", default=None, help="also write the result to this file")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    gpu = torch.device(args.device).type == "cuda"
    result = bench(
        device=args.device,
        pairs=args.pairs or (32 if gpu else 2),
        points=args.points or (10_000 if gpu else 2048),
        positives=args.positives,
        negatives=args.negatives,
        steps=args.steps or (20 if gpu else 5),
        amp=args.amp or ("bf16" if gpu else "none"),
        query_points=args.query_points,
    )
    print(json.dumps(result, indent=1))
    memory = result["peak_gpu_memory_gib"]
    print(
        f"\n{result['device']}: {result['clouds']} clouds x {result['points']} points, "
        f"amp {result['amp']}: {result['it_per_s']:.2f} it/s"
        + ("" if memory is None else f", peak {memory:.2f} GiB")
        + f"; FPS {result['fps_ms']:.1f} ms, ball query {result['ball_query_ms']:.1f} ms "
        f"({result['sampling_backend']}); query latency {result['query_ms']:.1f} ms "
        f"({result['query_points']} points)"
    )
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "w") as f:
            json.dump(result, f, indent=1)
        os.replace(tmp, path)


if __name__ == "__main__":
    main()

"""``make bench-sim`` (``python -m ugm.sim.bench``): where the simulator's time goes.

For each world count: the ``GarmentSim`` build time, then a drop of every garment (lifted by a
random point to 0.5 m, released, fallen onto the table: a crumpled state with self-contact),
then ``--frames`` timed frames with

- frames/s and ms per substep (wall clock, device synchronised);
- a per-kernel time table of one frame: on CUDA the GPU time of every kernel
  (``wp.timing_begin(cuda_filter=wp.TIMING_ALL)``, stepped without the CUDA graph); on the CPU,
  where Warp runs each launch synchronously on one thread, the wall time of every
  ``wp.launch``, plus the solver's phases (self-contact detection, the VBD iterations,
  the truncation passes inside them) so that work outside kernel launches (BVH refits) shows;
- the front/back layer order after the drop (``metrics.layer_order``: pairs crossed);
- self-play samples/s (one random pick-and-place with settling plus a 10,000-point
  observation per world), for the world counts in ``--sample-worlds``.

    python -m ugm.sim.bench --device cuda:0 --worlds 1 64 --out bench-sim.json
    python -m ugm.sim.bench --device cpu --profile cpu --resolution tiny --worlds 1
    python -m ugm.sim.bench --profile cpu --resolution tiny --set cloth.self_contact_gap=0.006
    python -m ugm.sim.bench --device cpu --graphs off   # launch by launch, against the graphs
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import math
import time

import numpy as np
import warp as wp
from omegaconf import OmegaConf

from ugm import conf
from ugm._atomic import save_npz, write_atomic
from ugm.garments import make_garment
from ugm.sim import metrics
from ugm.sim.config import SimConfig
from ugm.sim.sim import GRAVITY, GarmentSim

__all__ = ["add_sim_arguments", "bench", "main", "sim_arguments", "sim_config"]

DROP_HEIGHT = 0.5  # m
_PHASES = {  # SolverVBD method -> phase name (CPU wall time)
    "_collision_detection_penetration_free": "self-contact detection",
    "_initialize_particles": "initialisation (inertia step + its truncation)",
    "_solve_particle_iteration": "VBD iterations (incl. their truncation)",
    "_penetration_free_truncation": "truncation (all passes)",
}


def sim_config(profile: str, overrides: list[str] = (), *, device: str) -> SimConfig:
    """The ``sim=<profile>`` group of ugm's config with ``overrides`` (``key=value``, keys
    relative to ``sim``, e.g. ``cloth.self_contact_gap=0.006``) on ``device``."""
    cfg = conf.compose("train", [f"sim={profile}", *(f"sim.{o}" for o in overrides)])
    values = OmegaConf.to_container(cfg.sim, resolve=True)
    values["device"] = device
    return SimConfig.from_dict(values)


@contextlib.contextmanager
def _kernel_timer(device: str, solver):
    """Collects {name: [launches, ms]} of what runs inside: CUDA kernels' GPU time, or on the
    CPU each ``wp.launch``'s wall time and the solver's phases (names prefixed ``phase:``)."""
    table: dict[str, list] = collections.defaultdict(lambda: [0, 0.0])
    if wp.get_device(device).is_cuda:
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        try:
            yield table
        finally:
            wp.synchronize_device(device)
            for r in wp.timing_end():
                table[r.name][0] += 1
                table[r.name][1] += r.elapsed
        return
    launch = wp.launch

    def timed_launch(kernel, *args, **kwargs):
        start = time.perf_counter()
        out = launch(kernel, *args, **kwargs)
        row = table[getattr(kernel, "key", str(kernel))]
        row[0] += 1
        row[1] += 1e3 * (time.perf_counter() - start)
        return out

    def timed_method(name, method):
        def run(*args, **kwargs):
            start = time.perf_counter()
            out = method(*args, **kwargs)
            row = table["phase: " + _PHASES[name]]
            row[0] += 1
            row[1] += 1e3 * (time.perf_counter() - start)
            return out

        return run

    wp.launch = timed_launch
    for name in _PHASES:
        setattr(solver, name, timed_method(name, getattr(solver, name)))
    try:
        yield table
    finally:
        wp.launch = launch
        for name in _PHASES:
            delattr(solver, name)


def _crossed(sim: GarmentSim, held: list[np.ndarray], pairs: list) -> list[int]:
    """Per world, the layer pairs crossed now (``metrics.layer_order``), the pairs of particles
    a gripper held left out (its pinch moves them without the solver)."""
    return [
        metrics.layer_order(g, q, exclude=h, pairs=p).crossed
        for g, q, h, p in zip(sim.garments, sim.positions(), held, pairs, strict=True)
    ]


def _load_state(path: str, garments) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Positions and held-particle masks per world from a ``--save-state`` file."""
    with np.load(path) as data:
        if len(data.files) != 2 * len(garments):
            raise ValueError(
                f"--state {path} has {len(data.files) // 2} worlds, not {len(garments)}"
            )
        return (
            [data[f"world_{w}"] for w in range(len(garments))],
            [data[f"held_{w}"] for w in range(len(garments))],
        )


def _contact_counts(sim: GarmentSim) -> dict:
    """Self-contact pairs stored by the last detection, and rows whose buffer overflowed (their
    pairs beyond the buffer were dropped by Newton's detection)."""
    if not sim.config.cloth.self_contact:
        return {}
    info = sim.solver.trimesh_collision_info
    out = {}
    for name, count, size in (
        (
            "vertex_triangle",
            info.vertex_colliding_triangles_count,
            info.vertex_colliding_triangles_buffer_sizes,
        ),
        ("edge_edge", info.edge_colliding_edges_count, info.edge_colliding_edges_buffer_sizes),
    ):
        count, size = count.numpy(), size.numpy()
        out[f"{name}_contacts"] = int(np.minimum(count, size).sum())
        out[f"{name}_overflowing_rows"] = int((count > size).sum())
        out[f"{name}_max_per_row"] = int(count.max(initial=0))
    return out


def _kernel_rows(table: dict[str, list], frame_ms: float) -> list[dict]:
    rows = [
        {"name": name, "launches": n, "ms": ms, "share": ms / frame_ms}
        for name, (n, ms) in table.items()
    ]
    return sorted(rows, key=lambda r: (not r["name"].startswith("phase:"), -r["ms"]))


def add_sim_arguments(parser: argparse.ArgumentParser) -> None:
    """``--device``, ``--profile``, ``--resolution`` and ``--set``, as ugm's simulator
    benchmarks take them (resolve them with :func:`sim_arguments`)."""
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 if any)")
    parser.add_argument("--profile", default=None, help="sim config group (default: cpu on cpu)")
    parser.add_argument("--resolution", default=None, help="tops' resolution (tiny on cpu)")
    parser.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="sim overrides, e.g. iterations=5"
    )


def sim_arguments(args: argparse.Namespace) -> tuple[str, str, str]:
    """(device, profile, resolution) of :func:`add_sim_arguments`' parsed options: the first
    GPU with the ``default`` profile and resolution if there is one, else ``cpu`` with the
    ``cpu`` profile and tiny garments, for whatever is not given."""
    device = args.device or ("cuda:0" if wp.is_cuda_available() else "cpu")
    cuda = device.startswith("cuda")
    profile = args.profile or ("default" if cuda else "cpu")
    return device, profile, args.resolution or ("default" if cuda else "tiny")


def bench(
    worlds: int,
    *,
    config: SimConfig,
    resolution: str,
    frames: int,
    samples: bool,
    seed: int = 0,
    state: str | None = None,
    save_state: str | None = None,
    drop_height: float = DROP_HEIGHT,
    graphs: bool | None = None,
) -> dict:
    """One row of measurements for ``worlds`` tops (seeds ``seed``...) at ``resolution``.

    ``state``: an .npz of ``save_state`` to start the timed frames from (instead of dropping
    the garments from ``drop_height``, m: the same crumpled state for every setting compared);
    ``save_state``: where to write the state the timed frames start from. Both may hold
    ``{worlds}``, replaced by the world count. ``graphs``: as ``GarmentSim`` takes it."""
    device = config.device
    start = time.perf_counter()
    garments = [make_garment("tops", seed=seed + s, resolution=resolution) for s in range(worlds)]
    garments_s = time.perf_counter() - start
    start = time.perf_counter()
    sim = GarmentSim(garments, config=config, graphs=graphs)
    wp.synchronize_device(device)
    build_s = time.perf_counter() - start
    cfg = sim.config
    start = time.perf_counter()
    if state is None:
        drop = sim.drop(height=drop_height, seed=seed, settle=False)
        sim.step(math.ceil(math.sqrt(2.0 * drop_height / GRAVITY) * cfg.fps) + 2)  # fall, land
        drop_valid = sum(r.valid for r in drop)
        held_before = [np.zeros(len(g.vertices), dtype=bool) for g in garments]
    else:
        positions, held_before = _load_state(state.format(worlds=worlds), garments)
        sim.set_positions(positions)
        sim.step(1)
        drop_valid = worlds
    wp.synchronize_device(device)
    drop_s = time.perf_counter() - start
    held = [a | b for a, b in zip(held_before, sim.held_particles(), strict=True)]
    pairs = [metrics.layer_pairs(g) for g in garments]
    crossed_at_start = _crossed(sim, held, pairs)
    if save_state is not None:
        arrays = {f"world_{w}": q for w, q in enumerate(sim.positions())}
        save_npz(
            save_state.format(worlds=worlds), arrays | {f"held_{w}": h for w, h in enumerate(held)}
        )
    detections = int(sim.solver.detections.numpy()[0])
    start = time.perf_counter()
    sim.step(frames)
    wp.synchronize_device(device)
    seconds = time.perf_counter() - start
    frame_ms = 1e3 * seconds / frames
    detections = int(sim.solver.detections.numpy()[0]) - detections
    # the per-kernel table of one more frame, stepped without a CUDA graph
    use_graphs, sim._use_graphs = sim._use_graphs, False
    start = time.perf_counter()
    with _kernel_timer(device, sim.solver) as table:
        sim.step(1)
    profiled_ms = 1e3 * (time.perf_counter() - start)
    sim._use_graphs = use_graphs
    row = {
        "device": device,
        "device_name": wp.get_device(device).name,
        "worlds": worlds,
        "resolution": resolution,
        "particles": sim.model.particle_count,
        "colors": len(sim.model.particle_color_groups),
        "fps": cfg.fps,
        "substeps": cfg.substeps,
        "iterations": cfg.iterations,
        "cloth": dict(vars(cfg.cloth)),
        "graphs": sim._use_graphs,
        "garments_s": garments_s,
        "build_s": build_s,
        "drop_s": drop_s,
        "start": "dropped" if state is None else state.format(worlds=worlds),
        "drop_valid": drop_valid,
        **_contact_counts(sim),
        "frame_ms": frame_ms,
        "substep_ms": frame_ms / cfg.substeps,
        "detections_per_substep": detections / (frames * cfg.substeps),
        "frames_per_s": 1e3 / frame_ms,
        "ms_per_60th_s": frame_ms * cfg.fps / 60.0,
        "profiled_frame_ms": profiled_ms,
        "kernels": _kernel_rows(table, profiled_ms),
        "layer_pairs_crossed_at_start": crossed_at_start,
        "layer_pairs_crossed": _crossed(sim, held, pairs),
        "diverged": int(sim.diverged.sum()),
    }
    if samples:
        sim.reset()
        start = time.perf_counter()
        results = sim.random_deform(1, seed=seed + 1)
        sim.observe(10_000, seed=seed + 1)
        wp.synchronize_device(device)
        seconds = time.perf_counter() - start
        valid = sum(r.valid for r in results)
        row |= {
            "sample_s": seconds,
            "samples_per_s": valid / seconds,
            "sample_frames": max(r.frames for r in results),
        }
    return row


def _print_row(row: dict) -> None:
    cloth = row["cloth"]
    print(
        f"\n## {row['worlds']} world(s), {row['particles']} particles, {row['device_name']}: "
        f"{row['fps']:g} fps x {row['substeps']} substeps x {row['iterations']} iterations, "
        f"{row['colors']} colours, self-contact {cloth['self_contact']} "
        f"(margin {cloth['self_contact_margin']} m, gap {cloth['self_contact_gap']} m, "
        f"detection {cloth['self_contact_detection']}, "
        f"{row['detections_per_substep']:.2f} a substep), "
        f"{'frames from graphs' if row['graphs'] else 'launch by launch'}"
    )
    samples = (
        f", {row['samples_per_s']:.3f} samples/s ({row['sample_frames']} frames, "
        f"{row['sample_s']:.1f} s)"
        if "samples_per_s" in row
        else ""
    )
    print(
        f"build {row['build_s']:.2f} s (garments {row['garments_s']:.2f} s), "
        f"{row['frame_ms']:.1f} ms/frame = {row['substep_ms']:.2f} ms/substep, "
        f"{row['frames_per_s']:.2f} frames/s, {row['ms_per_60th_s']:.1f} ms per 1/60 s{samples}; "
        f"layer pairs crossed {row['layer_pairs_crossed']} (at the start "
        f"{row['layer_pairs_crossed_at_start']}), diverged {row['diverged']}"
    )
    if "vertex_triangle_contacts" in row:
        print(
            f"self-contact pairs: {row['vertex_triangle_contacts']} vertex-triangle "
            f"(max {row['vertex_triangle_max_per_row']} per vertex, "
            f"{row['vertex_triangle_overflowing_rows']} rows overflowing), "
            f"{row['edge_edge_contacts']} edge-edge (max {row['edge_edge_max_per_row']} per edge, "
            f"{row['edge_edge_overflowing_rows']} overflowing)"
        )
    what = "GPU" if row["device"].startswith("cuda") else "wall"
    print(f"one profiled frame: {row['profiled_frame_ms']:.1f} ms wall")
    print(f"| kernel / phase | launches | {what} ms per frame | share |")
    print("| --- | ---: | ---: | ---: |")
    kernel_ms = 0.0
    for k in row["kernels"]:
        if not k["name"].startswith("phase:"):
            kernel_ms += k["ms"]
        if k["share"] >= 0.005 or k["name"].startswith("phase:"):
            print(f"| `{k['name'][:90]}` | {k['launches']} | {k['ms']:.2f} | {k['share']:.0%} |")
    print(f"| all kernels | | {kernel_ms:.2f} | {kernel_ms / row['profiled_frame_ms']:.0%} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m ugm.sim.bench", description=__doc__.split("\n\n")[0]
    )
    add_sim_arguments(parser)
    parser.add_argument("--worlds", type=int, nargs="+", default=None, help="(1 64 gpu, 1 cpu)")
    parser.add_argument("--frames", type=int, default=None, help="timed frames (3 cpu, 10 gpu)")
    parser.add_argument(
        "--sample-worlds",
        type=int,
        nargs="*",
        default=None,
        help="world counts whose self-play sample is timed (default: those <= 16 on a GPU, "
        "none on the CPU)",
    )
    parser.add_argument(
        "--state", default=None, help="start from this --save-state .npz ({worlds}: the count)"
    )
    parser.add_argument(
        "--save-state", default=None, help="write the starting state here ({worlds}: the count)"
    )
    parser.add_argument("--drop-height", type=float, default=DROP_HEIGHT, help="m")
    parser.add_argument(
        "--graphs",
        choices=("auto", "on", "off"),
        default="auto",
        help="timed frames from recorded graphs (auto: wherever Warp can record them) or launch by launch",
    )
    parser.add_argument("--out", default=None, help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    args.device, profile, resolution = sim_arguments(args)
    cuda = args.device.startswith("cuda")
    frames = args.frames or (10 if cuda else 3)
    args.worlds = args.worlds or ([1, 64] if cuda else [1])
    if args.sample_worlds is None:
        args.sample_worlds = [w for w in args.worlds if w <= 16] if cuda else []
    if any(w < 1 for w in args.worlds) or frames < 1:
        parser.error("--worlds and --frames must be >= 1")
    config = sim_config(profile, args.set, device=args.device)
    print(f"sim={profile} {' '.join(args.set)}", flush=True)
    rows = []
    for w in args.worlds:
        rows.append(
            bench(
                w,
                config=config,
                resolution=resolution,
                frames=frames,
                samples=w in args.sample_worlds,
                state=args.state,
                save_state=args.save_state,
                drop_height=args.drop_height,
                graphs={"auto": None, "on": True, "off": False}[args.graphs],
            )
        )
        rows[-1] |= {"profile": profile, "overrides": list(args.set)}
        _print_row(rows[-1])
        if args.out:  # after every row, so a run cut short keeps what it measured
            write_atomic(args.out, lambda f: f.write(json.dumps(rows, indent=1)), binary=False)
    if len(rows) > 1:
        print("\n| worlds | particles | build s | ms/frame | ms/substep | frames/s | samples/s |")
        print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for r in rows:
            print(
                f"| {r['worlds']} | {r['particles']} | {r['build_s']:.1f} | "
                f"{r['frame_ms']:.1f} | {r['substep_ms']:.2f} | {r['frames_per_s']:.2f} | "
                f"{r.get('samples_per_s', float('nan')):.3f} |"
            )


if __name__ == "__main__":
    main()

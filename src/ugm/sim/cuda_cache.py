"""``python -m ugm.sim.cuda_cache``: the simulator's CUDA kernels compiled on a machine without a GPU.

On a fresh GPU machine Warp compiles every kernel module the simulator loads before the first
step: 16 modules in 130 s on an H100's host (docs/benchmarks.md), two minutes of every short
lease and of every new cluster job. Warp's compiler (NVRTC) ships in its wheel and needs no
GPU, so the same binaries can be made anywhere ahead of time and copied into the GPU machine's
kernel cache, where Warp finds them by the module's content hash and loads them instead of
compiling:

    python -m ugm.sim.cuda_cache --out .gpu_inputs/warp_cache            # here, ~8 min
    # on the GPU machine, before the first run:
    cp -r .gpu_inputs/warp_cache/. "$(python3 -m ugm.sim.cuda_cache --print-cache-dir | tail -n 1)"

Which modules a run loads, their overloads and their block sizes depend on what it simulates,
so the modules are found by running a small workload on the CPU (a tiny top: a drop, one timed
frame, a random pick-and-place and an observation, for each of ``DEFAULT_SETTINGS``) and
compiling, for each ``--arch``, every module as it loads. A module whose code changes gets a
new hash: make the cache again after changing a kernel. Modules the GPU loads and the CPU does
not (the tiled cloth solve) are compiled there as before.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import warp as wp
from warp._src.context import Module

__all__ = ["DEFAULT_SETTINGS", "GPU_BLOCK_DIMS", "compile_module", "compiling_on_load", "main"]

DEFAULT_ARCHS = (90,)  # H100 and H200
# (profile, overrides) of the workload: what the GPU jobs run (tools/gpu_*_job.sh)
DEFAULT_SETTINGS = (
    ("cpu", ()),
    ("default", ()),
    ("default", ("cloth.self_contact_detection=moved",)),
)
# Block sizes a GPU may launch a module's kernels with where the code asks for one: Newton's
# self-contact detection sizes its blocks by the edge count and the GPU's SM count (8, 16 or
# 32 threads; a CPU launch always asks for 16). A module's binary is per block size.
GPU_BLOCK_DIMS = (8, 16, 32)


def compile_module(
    module: Module, out_dir: str | os.PathLike, *, arch: int, block_dim: int | None = None
) -> Path:
    """Compile ``module`` for CUDA ``arch`` and ``block_dim`` threads a block (default: the
    module's own) into ``out_dir`` laid out as Warp's kernel cache
    (``wp_<module>_<hash>/wp_<module>_<hash>.sm<arch>.cubin`` and its ``.meta``; the source
    is not kept). Returns the module's folder; a binary already there is not made again.

    A GPU machine loads this binary where Warp builds CUBIN for it: a driver older than Warp's
    NVRTC (the lent H100s and H200s: driver 13.0, NVRTC 13.4). With a newer driver Warp
    builds PTX instead, does not look for these, and compiles as it would without them."""
    if block_dim is None:
        block_dim = module.options["block_dim"]
    folder = Path(out_dir) / module.get_module_identifier(block_dim=block_dim)
    # Warp's own per-load compile (``wp.compile_aot_module`` has no block size): it writes the
    # binary and its metadata into the folder whole, and skips one already there
    options = module.resolve_options(wp.config, block_dim=block_dim)
    module._compile(None, folder, output_arch=arch, use_ptx=False, options=options)
    for source in folder.glob("*.cu"):
        source.unlink()
    return folder


@contextmanager
def compiling_on_load(out_dir: str | os.PathLike, *, archs=DEFAULT_ARCHS) -> Iterator[list[Path]]:
    """Inside, every Warp module that loads (on any device) is also compiled for each of
    ``archs`` into ``out_dir`` (``compile_module``), once per content: a module loaded again
    after its kernels changed (a generic kernel's new overload) is compiled again, as a GPU
    would; one launched with a block size of its own is also compiled for that size and for
    each of ``GPU_BLOCK_DIMS``. Yields the list of module folders written, filled as they load."""
    folders: list[Path] = []
    done: set[tuple[str, bytes, int]] = set()
    load, launch = Module.load, wp.launch

    def compile_once(module: Module, block_dims) -> None:
        for block_dim in block_dims:
            block_dim = module.options["block_dim"] if block_dim is None else block_dim
            key = (module.name, module.get_module_hash(block_dim), block_dim)
            if key not in done:
                done.add(key)
                for arch in archs:
                    folders.append(compile_module(module, out_dir, arch=arch, block_dim=block_dim))

    def load_and_compile(self, device, *args, **kwargs):
        compile_once(self, [None])
        return load(self, device, *args, **kwargs)

    def launch_and_compile(kernel, *args, block_dim=None, **kwargs):
        if block_dim is not None and block_dim > 0:
            compile_once(kernel.module, sorted({block_dim, *GPU_BLOCK_DIMS}))
        return launch(kernel, *args, block_dim=block_dim, **kwargs)

    Module.load, wp.launch = load_and_compile, launch_and_compile
    try:
        yield folders
    finally:
        Module.load, wp.launch = load, launch


def _run_workload(settings) -> None:
    """A tiny top on the CPU through each setting: a drop, a frame, a pick-and-place and an
    observation (``ugm.sim.bench``'s row with samples)."""
    from ugm.sim.bench import bench, sim_config

    for n, (profile, overrides) in enumerate(settings, start=1):
        print(f"workload {n} / {len(settings)}: sim={profile} {' '.join(overrides)}", flush=True)
        config = sim_config(profile, list(overrides), device="cpu")
        bench(1, config=config, resolution="tiny", frames=1, samples=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m ugm.sim.cuda_cache", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--out", type=Path, help="kernel-cache folder to fill")
    parser.add_argument(
        "--arch", type=int, nargs="+", default=list(DEFAULT_ARCHS), help="CUDA archs (90)"
    )
    parser.add_argument(
        "--print-cache-dir", action="store_true", help="print Warp's kernel cache folder, exit"
    )
    args = parser.parse_args(argv)
    if args.print_cache_dir:
        wp.config.quiet = True
        wp.init()
        print(wp.config.kernel_cache_dir)
        return
    if args.out is None:
        parser.error("--out is required")
    if any(a < 50 for a in args.arch):
        parser.error(f"--arch {args.arch}: CUDA compute capabilities such as 90 (sm_90)")
    wp.init()
    start = time.perf_counter()
    with compiling_on_load(args.out, archs=args.arch) as folders:
        _run_workload(DEFAULT_SETTINGS)
    print(
        f"{len(folders)} modules compiled for sm {args.arch} in {time.perf_counter() - start:.0f} s"
    )
    size = sum(f.stat().st_size for f in args.out.rglob("*") if f.is_file())
    print(f"{args.out}: {len(list(args.out.iterdir()))} modules, {size / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()

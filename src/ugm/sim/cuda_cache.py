"""``python -m ugm.sim.cuda_cache``: the simulator's CUDA kernels compiled on a machine without a GPU.

On a fresh GPU machine Warp compiles every kernel module the simulator loads before the first
step: 16 modules in 130 s on an H100's host (docs/benchmarks.md), two minutes of every short
lease and of every new cluster job. Warp's compiler (NVRTC) ships in its wheel and needs no
GPU, so the same binaries can be made anywhere ahead of time (``wp.compile_aot_module``) and
copied into the GPU machine's kernel cache, where Warp finds them by the module's content hash
and loads them instead of compiling:

    python -m ugm.sim.cuda_cache --out .gpu_inputs/warp_cache            # here, ~5-10 min
    # on the GPU machine, before the first run:
    cp -r .gpu_inputs/warp_cache/. "$(python3 -m ugm.sim.cuda_cache --print-cache-dir)"

Which modules a run loads, and their overloads, depend on what it simulates, so the modules
are found by running a small workload on the CPU (tiny tops: a drop, one timed frame, a random
pick-and-place and an observation, for each physics profile and setting in ``--settings``)
and compiling, for each ``--arch``, every module that loads. A module whose code changes gets
a new hash: make the cache again after changing a kernel. Modules the GPU loads and the CPU
does not (the tiled cloth solve) are compiled there as before.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import warp as wp
from warp._src.context import Module

__all__ = ["DEFAULT_SETTINGS", "compile_module", "compiling_on_load", "main"]

DEFAULT_ARCHS = (90,)  # H100 and H200
# (profile, overrides) of the workload: what the GPU jobs run (tools/gpu_*_job.sh)
DEFAULT_SETTINGS = (
    ("cpu", ()),
    ("default", ()),
    ("default", ("cloth.self_contact_detection=moved",)),
)


def compile_module(module: Module, out_dir: str | os.PathLike, *, arch: int) -> Path:
    """Compile ``module`` for CUDA ``arch`` into ``out_dir`` laid out as Warp's kernel cache
    (``wp_<module>_<hash>/wp_<module>_<hash>.sm<arch>.cubin`` and its ``.meta``; the source
    is not kept). Returns the module's folder; a binary already there is not made again.

    A GPU machine loads this binary where Warp builds CUBIN for it: a driver older than Warp's
    NVRTC (the lent H100s and H200s: driver 13.0, NVRTC 13.4). With a newer driver Warp
    builds PTX instead, does not look for these, and compiles as it would without them."""
    name = module.get_module_identifier()  # wp_<module>_<hash>, the GPU's default block size
    folder = Path(out_dir) / name
    if (folder / f"{name}.sm{arch}.cubin").is_file():
        return folder
    with tempfile.TemporaryDirectory() as build:
        wp.compile_aot_module(module, arch=arch, module_dir=build, use_ptx=False)
        folder.mkdir(parents=True, exist_ok=True)
        # the binary last, each file whole: a binary in the folder means the module is there
        parts = sorted(Path(build).glob(f"{name}.*"), key=lambda p: p.suffix == ".cubin")
        for part in parts:
            if part.suffix != ".cu":
                partial = folder / f".{part.name}.partial"
                shutil.copyfile(part, partial)
                os.replace(partial, folder / part.name)
    return folder


@contextmanager
def compiling_on_load(out_dir: str | os.PathLike, *, archs=DEFAULT_ARCHS) -> Iterator[list[Path]]:
    """Inside, every Warp module that loads (on any device) is also compiled for each of
    ``archs`` into ``out_dir`` (``compile_module``), once per content: a module loaded again
    after its kernels changed (a generic kernel's new overload) is compiled again, as a GPU
    would. Yields the list of module folders written, filled as they load."""
    folders: list[Path] = []
    seen: set[tuple[str, bytes]] = set()
    load = Module.load

    def load_and_compile(self, device, *args, **kwargs):
        key = (self.name, self.get_module_hash())
        if key not in seen:
            seen.add(key)
            for arch in archs:
                folders.append(compile_module(self, out_dir, arch=arch))
        return load(self, device, *args, **kwargs)

    Module.load = load_and_compile
    try:
        yield folders
    finally:
        Module.load = load


def _run_workload(settings) -> None:
    """A tiny top on the CPU through each setting: a drop, a frame, a pick-and-place and an
    observation (``ugm.sim.bench``'s row with samples)."""
    from ugm.sim.bench import bench, sim_config

    for profile, overrides in settings:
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

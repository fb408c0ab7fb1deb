"""CUDA kernels compiled ahead of time on a machine without a GPU (``ugm.sim.cuda_cache``)."""

from __future__ import annotations

import pytest

from ugm.sim import cuda_cache


def test_a_module_compiles_for_the_gpu_into_the_kernel_cache_layout(tmp_path):
    import warp as wp

    import ugm.sim._kernels  # noqa: F401 (its kernels make up the module)

    module = wp.get_module("ugm.sim._kernels")
    folder = cuda_cache.compile_module(module, tmp_path, arch=90)
    name = f"wp_ugm.sim._kernels_{module.get_module_hash().hex()[:7]}"
    assert folder == tmp_path / name  # where a GPU machine's Warp looks for it
    binary = folder / f"{name}.sm90.cubin"
    assert binary.stat().st_size > 0 and (folder / f"{name}.meta").is_file()
    assert not list(folder.glob("*.cu"))  # the source is not kept
    made = binary.stat().st_mtime_ns
    assert cuda_cache.compile_module(module, tmp_path, arch=90) == folder
    assert binary.stat().st_mtime_ns == made  # already there: not compiled again


def test_the_command_names_what_is_wrong(capsys):
    with pytest.raises(SystemExit):
        cuda_cache.main([])
    assert "--out is required" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cuda_cache.main(["--out", "x", "--arch", "9"])
    assert "--arch [9]" in capsys.readouterr().err


def test_modules_that_load_are_compiled_for_each_block_size_a_gpu_may_use(tmp_path):
    import numpy as np
    import warp as wp

    @wp.kernel(module="unique")
    def double(values: wp.array(dtype=float)):
        i = wp.tid()
        values[i] = 2.0 * values[i]

    values = wp.array(np.ones(4, dtype=np.float32), device="cpu")
    with cuda_cache.compiling_on_load(tmp_path) as folders:
        wp.launch(double, dim=4, inputs=[values], device="cpu")  # the module's own block size
        wp.launch(double, dim=4, inputs=[values], device="cpu", block_dim=16)
    assert np.allclose(values.numpy(), 4.0)  # the launches ran as before
    module = double.module
    expected = {module.get_module_identifier(block_dim=b) for b in (256, 8, 16, 32)}
    assert {folder.name for folder in folders} == expected
    for name in expected:
        assert (tmp_path / name / f"{name}.sm90.cubin").is_file()
    assert wp.launch is not None and "compile" not in wp.launch.__name__  # the hooks are gone

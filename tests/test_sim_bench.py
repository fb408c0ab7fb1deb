"""``python -m ugm.sim.bench`` (``make bench-sim``) on the CPU: a tiny top, a few frames."""

from __future__ import annotations

import json

from ugm.sim import bench


def test_bench_prints_the_kernel_table_and_writes_rows(tmp_path, capsys):
    out, state = tmp_path / "bench.json", tmp_path / "start_{worlds}.npz"
    args = ["--device", "cpu", "--profile", "cpu", "--resolution", "tiny", "--frames", "1"]
    bench.main([*args, "--drop-height", "0.05", "--save-state", str(state), "--out", str(out)])
    printed = capsys.readouterr().out
    assert "| kernel / phase | launches | wall ms per frame | share |" in printed
    assert "`solve_elasticity`" in printed and "phase: self-contact detection" in printed
    (row,) = json.loads(out.read_text())
    assert row["worlds"] == 1 and row["substeps"] == 10 and row["iterations"] == 4
    assert row["frame_ms"] > 0 and row["build_s"] > 0 and row["diverged"] == 0
    assert row["vertex_triangle_contacts"] > 0 and row["layer_pairs_crossed"] == [0]
    names = {k["name"] for k in row["kernels"]}
    assert {"solve_elasticity", "edge_colliding_edges_detection_kernel"} <= names
    assert row["graphs"] and "frames from graphs" in printed  # the CPU steps from graphs too
    # a second run starts from the saved state, with a knob changed, launch by launch
    more = ["--set", "iterations=2", "--graphs", "off"]
    bench.main([*args, "--state", str(state), "--out", str(out), *more])
    (row,) = json.loads(out.read_text())
    assert row["iterations"] == 2 and row["start"].endswith("start_1.npz")
    assert not row["graphs"] and "launch by launch" in capsys.readouterr().out


def test_selfplay_bench_compares_recycling_with_lockstep(tmp_path, capsys):
    """``python -m ugm.data.bench`` (``make bench-selfplay``): both schedules on the same two
    tops, every move counted as a sample."""
    from ugm.data import bench as selfplay_bench

    out = tmp_path / "selfplay.json"
    selfplay_bench.main(
        ["--device", "cpu", "--worlds", "2", "--states", "1", "--points", "200",
         "--set", "settle_frames=2", "camera.resolution=96", "--out", str(out)]
    )  # fmt: skip
    recycled, lockstep = json.loads(out.read_text())
    assert (recycled["recycle"], lockstep["recycle"]) == (True, False)
    for row in (recycled, lockstep):
        assert row["moves"] == 2 and row["frames"] > 0 and row["samples_per_s"] > 0
        assert row["world_frames_per_move"] == row["frames"]  # 2 worlds x frames / 2 moves
    printed = capsys.readouterr().out
    assert "| recycle |" in printed and "| lockstep |" in printed

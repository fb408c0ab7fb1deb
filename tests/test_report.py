"""ugm.report: read back offline runs that wandb itself wrote, and the tables built from them."""

import json
import os
import subprocess
import sys
import warnings

import pytest

from ugm.report import (
    Run,
    RunFileError,
    TruncatedRunWarning,
    build_tables,
    find_runs,
    read_run,
)
from ugm.report.cli import main

BIG = "x" * 70_000  # a history value longer than two 32 KiB blocks: split into first/middle/last


def _task(task, init, category, policy, *, ablation="full", strategy=None, episodes=50):
    return {
        "task": task,
        "strategy": strategy,
        "category": category,
        "policy": policy,
        "init": init,
        "episodes": episodes,
        "ckpt": None if policy != "ours" else "outputs/tops/ckpt/last.ckpt",
        "ablation": ablation,
    }


def _corr(category, ablation, methods):
    summary = {}
    for i, method in enumerate(methods):
        for j, kind in enumerate(("deform", "object")):
            summary[f"{method}/{kind}/mean_error_cm"] = 2.25 + i + 0.5 * j
            summary[f"{method}/{kind}/median_error_cm"] = 1.75 + i + 0.5 * j  # cm, not a share
            summary[f"{method}/{kind}/acc_2cm"] = 0.5625 - 0.125 * i
            summary[f"{method}/{kind}/acc_5cm"] = 0.875 - 0.125 * i
    config = {"category": category, "ablation": ablation, "ckpt": "c.ckpt", "phases": ["coarse"]}
    return {"job_type": "eval_corr", "config": config, "summary": summary, "history": []}


# In the order they are logged (so later ones are newer).
RUNS = {
    "unfold_old": {
        "job_type": "evaluate",
        "config": _task("unfold", "RAND", "tops", "ours"),
        "history": [{"episode": 0, "coverage": 0.5}],
        "summary": {"success_rate": 0.5, "success_ci_low": 0.25, "success_ci_high": 0.75},
    },
    "unfold_new": {
        "job_type": "evaluate",
        "config": _task("unfold", "RAND", "tops", "ours"),
        "history": [
            {"episode": i, "coverage": {"final": 0.25 * i, "best": 0.5}, "flags": [i, "ok"]}
            for i in range(3)
        ],
        "summary": {
            "success_rate": 0.62,
            "success_ci_low": 0.48,
            "success_ci_high": 0.75,
            "episodes": 50,
            "failed_episodes": 2,
            "mean_coverage": 0.8125,
            "per_category": {"tops": {"n": 50}},
        },
    },
    "fold_random": {
        "job_type": "evaluate",
        "config": _task("fold", "FLING", "dress", "random", strategy="two_step"),
        "history": [],
        "summary": {"success_rate": 0.1, "success_ci_low": 0.05, "success_ci_high": 0.2},
    },
    "fold_wo_cd": {
        "job_type": "evaluate",
        "config": _task("fold", "FLAT", "tops", "ours", ablation="w/o CD"),
        "history": [],
        "summary": {"success_rate": 0.3, "success_ci_low": 0.2, "success_ci_high": 0.4},
    },
    "fold_full": {
        "job_type": "evaluate",
        "config": _task("fold", "FLAT", "tops", "ours"),
        "history": [],
        "summary": {"success_rate": 0.84, "success_ci_low": 0.7, "success_ci_high": 0.9},
    },
    "fold_mirror": {  # ugm-evaluate policy=ours mirror_ensemble=true: a row of its own
        "job_type": "evaluate",
        "config": {**_task("fold", "FLAT", "tops", "ours"), "mirror_ensemble": True},
        "history": [],
        "summary": {"success_rate": 0.5, "success_ci_low": 0.3, "success_ci_high": 0.7},
    },
    "fold_5shot_wo_fa": {  # ugm-evaluate policy=ours shots=5 ablation_label="w/o FA"
        "job_type": "evaluate",
        "config": {**_task("fold", "FLAT", "tops", "ours", ablation="w/o FA"), "shots": 5},
        "history": [],
        "summary": {"success_rate": 0.75, "success_ci_low": 0.4, "success_ci_high": 0.9},
    },
    "corr_full": _corr("tops", "full", ("ours", "untrained", "geometric")),
    "adapt_fold": {  # ugm-adapt: the task's points before (w/o FA) and after (FA)
        "job_type": "eval_adapt",
        "config": {"category": "tops", "task": "fold.thirds", "ablation": "full", "shots": 5},
        "history": [],
        "summary": {
            "before/mean_error_cm": 6.5,
            "before/acc_2cm": 0.25,
            "before/acc_5cm": 0.5,
            "after/mean_error_cm": 3.25,
            "after/acc_2cm": 0.5,
            "after/acc_5cm": 0.75,
            "oracle/mean_error_cm": 0.5,
            "queries": 64,
        },
    },
    "corr_wo_c2f": _corr("tops", "w/o C2F", ("ours", "untrained")),
    "crashed": {  # an evaluation that never wrote its success rate
        "job_type": "evaluate",
        "config": _task("hang", "RAND", "trousers", "ours"),
        "history": [{"episode": 0, "log": BIG}, {"episode": 1}],
        "summary": {},
    },
}

MAKE_RUNS = """
import json, sys, wandb
runs = json.load(open(sys.argv[1]))
for name, spec in runs.items():
    run = wandb.init(mode="offline", dir=sys.argv[2], project="ugm-test", name=name,
                     job_type=spec["job_type"], config=spec["config"])
    for row in spec["history"]:
        wandb.log(row)
    for key, value in spec["summary"].items():
        run.summary[key] = value
    wandb.finish()
"""


def _make_runs(root, specs: dict):
    """Real offline runs of ``specs``, written by wandb itself in one subprocess (one wandb
    service) under ``root/outputs``; returns that directory."""
    spec = root / "spec.json"
    spec.write_text(json.dumps(specs))
    env = {**os.environ, "WANDB_SILENT": "true", "WANDB_MODE": "offline"}
    for var in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):
        env[var] = str(root / "wandb-home")
    out = root / "outputs" / "eval"
    out.mkdir(parents=True)
    subprocess.run([sys.executable, "-c", MAKE_RUNS, spec, out], env=env, check=True)
    return root / "outputs"


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory):
    return _make_runs(tmp_path_factory.mktemp("runs"), RUNS)


@pytest.fixture(scope="module")
def runs(runs_dir):
    return {run.name: run for run in map(read_run, find_runs(runs_dir))}


def test_finds_every_run_and_reads_it_back(runs_dir, runs):
    paths = find_runs(runs_dir)
    assert len(paths) == len(RUNS)
    assert all(p.parent.name.startswith("offline-run-") and p.suffix == ".wandb" for p in paths)
    assert set(runs) == set(RUNS)
    for name, spec in RUNS.items():
        run = runs[name]
        assert run.run_id and run.path.name == f"run-{run.run_id}.wandb"
        assert run.job_type == spec["job_type"] and run.project == "ugm-test"
        assert run.finished and run.exit_code == 0
        assert run.config == spec["config"]  # None, strings, ints and lists come back as logged
        for key, value in spec["summary"].items():
            assert run.summary[key] == value
            assert type(run.summary[key]) is type(value)
        assert len(run.history) == len(spec["history"])
        for step, (row, logged) in enumerate(zip(run.history, spec["history"], strict=True)):
            assert row["_step"] == step
            assert {k: v for k, v in row.items() if not k.startswith("_")} == logged
    starts = [runs[name].start_time for name in RUNS]
    assert starts == sorted(starts)
    # The final summary holds the last value wandb.log gave each history key, nested as logged.
    assert runs["unfold_new"].summary["coverage"] == {"final": 0.5, "best": 0.5}
    assert runs["crashed"].history[0]["log"] == BIG
    assert read_run(runs["unfold_new"].path.parent).config == RUNS["unfold_new"]["config"]


def _table(markdown, *, label_columns=1):
    """A Markdown table -> (header, {row label: cells}); the label joins the first columns."""
    rows = [
        [cell.strip() for cell in line.strip("|").split("|")]
        for line in markdown.splitlines()
        if line.startswith("|")
    ]
    header, body = rows[0], rows[2:]
    return header, {" ".join(r[:label_columns]): r[label_columns:] for r in body}


def test_ablation_ordering_names_the_worst_variant(tmp_path):
    def corr(ablation, error):
        run = _corr("tops", ablation, ("ours", "geometric"))
        run["summary"]["ours/all/mean_error_cm"] = error
        return run

    specs = {"a": corr("full", 3.0), "b": corr("w/o CD", 9.0), "c": corr("w/o C2F", 4.0)}
    specs["d"] = corr("w/o CO", 12.0)
    runs = [read_run(p) for p in find_runs(_make_runs(tmp_path, specs))]
    header, rows = _table(build_tables([r for r in runs if r.name != "d"])["ablation_ordering"])
    assert header == [
        "Category", "ours variants (mean error, cm)", "worst", "w/o CD worst", "apart"
    ]  # fmt: skip
    assert rows["tops"] == ["full 3.00, w/o C2F 4.00, w/o CD 9.00", "w/o CD", "yes", "–"]
    assert _table(build_tables(runs)["ablation_ordering"])[1]["tops"][1:] == ["w/o CO", "no", "–"]


def test_ablation_ordering_says_whether_the_worst_is_beyond_the_garments_spread(tmp_path):
    def corr(category, ablation, error, low, high):
        run = _corr(category, ablation, ("ours", "geometric"))
        run["summary"] |= {
            "ours/all/mean_error_cm": error,
            "ours/all/vs_geometric": error / 10.0,  # geometric's error 10 cm
            "ours/all/vs_geometric_low": low,
            "ours/all/vs_geometric_high": high,
        }
        return run

    specs = {  # tops: the worst's interval above the other's; dress: the two overlap
        "a": corr("tops", "full", 3.0, 0.2, 0.4),
        "b": corr("tops", "w/o CD", 9.0, 0.7, 1.1),
        "c": corr("dress", "full", 6.0, 0.4, 0.8),
        "d": corr("dress", "w/o CD", 9.0, 0.7, 1.1),
    }
    runs = [read_run(p) for p in find_runs(_make_runs(tmp_path, specs))]
    _, rows = _table(build_tables(runs)["ablation_ordering"])
    listed = "full 3.00 (x0.30 [0.20, 0.40]), w/o CD 9.00 (x0.90 [0.70, 1.10])"
    assert rows["tops"] == [listed, "w/o CD", "yes", "yes"]
    assert rows["dress"][1:] == ["w/o CD", "yes", "no: intervals overlap"]


def test_tables_hold_the_logged_numbers(runs):
    tables = build_tables(list(runs.values()))
    assert list(tables) == ["unfold", "fold", "ablation", "correspondence", "adaptation", "runs"]

    header, rows = _table(tables["unfold"])
    assert header[:4] == ["Policy", "RAND tops", "RAND dress", "RAND trousers"]
    assert header[4:] == ["DROP tops", "DROP dress", "DROP trousers"]
    assert rows["ours"] == ["62% (48-75) [1]", "–", "–", "–", "–", "–"]
    new, old = runs["unfold_new"], runs["unfold_old"]
    note = next(line for line in tables["unfold"].splitlines() if line.startswith("[1]"))
    assert "2 runs fill this cell" in note and f"the newest, {new.run_id}" in note
    assert f"older: {old.run_id}" in note and "2 of 50 episodes failed" in note
    assert "Source: 2 `ugm-evaluate` runs" in tables["unfold"]

    header, rows = _table(tables["fold"])
    assert header[1:4] == ["FLAT tops", "FLAT dress", "FLAT trousers"]
    # the ablation run is not a 'fold' row; the mirror ensemble's is, apart from ours
    assert list(rows) == ["random (two_step)", "ours", "ours+mirror"]  # ours and its variants last
    assert rows["random (two_step)"][4] == "10% (5-20)"  # FLING dress
    assert rows["ours"] == ["84% (70-90)", "–", "–", "–", "–", "–"]
    assert rows["ours+mirror"] == ["50% (30-70)", "–", "–", "–", "–", "–"]

    header, rows = _table(tables["ablation"])
    assert header == ["Method", "fold FLAT tops", "fold FLAT dress", "fold FLAT trousers"]
    assert rows == {  # each variant of ours (5 demos, the mirror ensemble) has rows of its own
        "ours w/o CD": ["30% (20-40)", "–", "–"],
        "ours (full)": ["84% (70-90)", "–", "–"],
        "ours+5shot w/o FA": ["75% (40-90)", "–", "–"],
        "ours+mirror (full)": ["50% (30-70)", "–", "–"],
    }

    header, rows = _table(tables["correspondence"], label_columns=2)
    kind_columns = ["error (cm)", "median (cm)", "acc@2cm", "acc@5cm"]
    assert header[2:] == [f"{kind} {c}" for kind in ("deform", "object") for c in kind_columns]
    assert list(rows) == ["tops ours", "tops ours w/o C2F", "tops untrained [1]", "tops geometric"]
    # the median is an error in cm like the mean (runs with it were once refused as shares)
    assert rows["tops ours"] == ["2.25", "1.75", "56%", "88%", "2.75", "2.25", "56%", "88%"]
    assert rows["tops ours w/o C2F"] == rows["tops ours"]
    assert rows["tops untrained [1]"] == [
        "3.25",
        "2.75",
        "44%",
        "75%",
        "3.75",
        "3.25",
        "44%",
        "75%",
    ]
    assert rows["tops geometric"] == ["4.25", "3.75", "31%", "62%", "4.75", "4.25", "31%", "62%"]
    assert f"the newest, {runs['corr_wo_c2f'].run_id}" in tables["correspondence"]
    assert "Source: 2 `ugm-eval-corr` runs" in tables["correspondence"]

    header, rows = _table(tables["adaptation"], label_columns=3)
    assert header[3:6] == ["Demos", "w/o FA error (cm)", "w/o FA acc@2cm"]
    assert header[7:] == ["FA error (cm)", "FA acc@2cm", "FA acc@5cm", "oracle error (cm)"]
    assert rows == {
        "tops fold.thirds ours": ["5", "6.50", "25%", "50%", "3.25", "50%", "75%", "0.50"]
    }
    assert "Source: 1 `ugm-adapt` runs" in tables["adaptation"]

    read = "Read 11 runs: 7 task evaluations, 1 adaptation evaluations and 2 correspondence"
    assert read in tables["runs"]
    crashed = runs["crashed"].run_id
    assert f"{crashed}" in tables["runs"] and "summary has no 'success_rate'" in tables["runs"]


def test_corrupt_file_is_a_clear_error(runs, tmp_path):
    data = bytearray(runs["fold_full"].path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "run-bad.wandb"
    bad.write_bytes(bytes(data))
    with pytest.raises(RunFileError, match=r"run-bad\.wandb.*(checksum mismatch|past the end)"):
        read_run(bad)
    (tmp_path / "run-text.wandb").write_text("not a run")
    with pytest.raises(RunFileError, match=r"run-text\.wandb: not a wandb run file"):
        read_run(tmp_path / "run-text.wandb")


@pytest.mark.parametrize("cut", ["inside_split_record", "last_bytes"])
def test_truncated_tail_is_read_with_a_warning(runs, tmp_path, cut):
    data = runs["crashed"].path.read_bytes()
    size = 40_000 if cut == "inside_split_record" else len(data) - 3
    part = tmp_path / "run-part.wandb"
    part.write_bytes(data[:size])
    with pytest.warns(TruncatedRunWarning, match=r"run-part\.wandb: ends in a partial"):
        run = read_run(part)
    assert run.config == RUNS["crashed"]["config"]
    assert not run.finished  # the exit record was lost with the tail
    assert len(run.history) == (0 if cut == "inside_split_record" else 2)


def test_cli_writes_the_report(runs_dir, tmp_path, capsys):
    out = tmp_path / "report" / "tables.md"
    assert main(["--runs", str(runs_dir), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# ugm results") and "From 11 offline wandb runs" in text
    assert "## unfold: success rate (%)" in text and "## Correspondence quality" in text
    assert "## Few-shot adaptation: task points on held-out garments" in text

    with pytest.raises(SystemExit):
        main(["--runs", str(tmp_path / "missing")])
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        main(["--runs", str(tmp_path / "empty")])
    assert "no offline wandb runs" in capsys.readouterr().err


def test_cli_stops_at_a_corrupt_run_unless_told_to_skip(runs, tmp_path, capsys):
    for name in ("fold_full", "unfold_new"):
        run_dir = tmp_path / "runs" / runs[name].path.parent.name
        run_dir.mkdir(parents=True)
        data = bytearray(runs[name].path.read_bytes())
        if name == "fold_full":
            data[200] ^= 0xFF
        (run_dir / runs[name].path.name).write_bytes(bytes(data))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["--runs", str(tmp_path / "runs")]) == 1
        assert "pass --skip-bad" in capsys.readouterr().err
        assert main(["--runs", str(tmp_path / "runs"), "--skip-bad"]) == 0
    captured = capsys.readouterr()
    assert "skipping" in captured.err and runs["fold_full"].path.name in captured.err
    assert "62% (48-75)" in captured.out


def test_bad_values_are_skipped_with_their_reason(tmp_path):
    def run(run_id, start, config, summary, job_type="evaluate"):
        path = tmp_path / f"run-{run_id}.wandb"
        return Run(
            run_id,
            path,
            config=config,
            summary=summary,
            job_type=job_type,
            start_time=start,
            exit_code=0,
        )

    ours = _task("hang", "FLING", "dress", "ours")
    runs = [
        run("newer", 20.0, ours, {"success_rate": 0.25}),
        run("older", 10.0, ours, {"success_rate": 0.75}),
        run("above1", 30.0, ours, {"success_rate": 1.5}),
        run("textrate", 30.0, ours, {"success_rate": "0.5"}),
        run("noinit", 30.0, {**ours, "init": None}, {"success_rate": 0.5}),
        run("abl", 30.0, _task("hang", "FLING", "dress", "random", ablation="w/o FA"), {}),
        run("train", 30.0, {}, {}, job_type="train"),
    ]
    tables = build_tables(runs)
    assert list(tables) == ["hang", "runs"]
    assert _table(tables["hang"])[1]["ours"][4] == "25% [1]"  # FLING dress: the newer run
    skipped = tables["runs"]
    assert "summary['success_rate'] is 1.5, expected a fraction in [0, 1]" in skipped
    assert "summary['success_rate'] is '0.5', expected a finite number" in skipped
    assert "config['init'] is None, expected a string" in skipped
    assert "ablations are tabulated for policy 'ours' only" in skipped
    assert "not tabulated: 1 of job_type train" in skipped

"""Markdown tables shaped like the paper's Tables 1-4, built from ugm's offline wandb runs.

Task evaluation runs (`ugm-evaluate`, job_type "evaluate") fill one success-rate table per task
(policies x initial states x categories, like the paper's Tables 1-3) and the ablation table
(w/o CO, w/o CD, w/o C2F, w/o FA and the full method x the task settings that have ablation
runs, like Table 4). Correspondence evaluation runs (`ugm-eval-corr`, job_type "eval_corr") fill
the correspondence-quality table; few-shot adaptation runs (`ugm-adapt`, job_type "eval_adapt")
the adaptation table: the task's points on held-out garments without FA (the trained
checkpoint) and with it. Where several runs fill one cell, the newest run (by wandb's
start time) is shown and a note under the table names the others.
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from ugm.garments import CATEGORIES
from ugm.report._run import Run
from ugm.tasks import ours_variant_tag

EMPTY = "–"
TASK_ORDER = ("unfold", "fold", "hang")
TASK_INITS = {"unfold": ("RAND", "DROP"), "fold": ("FLAT", "FLING"), "hang": ("RAND", "FLING")}
INIT_ORDER = ("RAND", "DROP", "FLAT", "FLING")
ABLATION_ORDER = ("w/o CO", "w/o CD", "w/o C2F", "w/o FA", "full")  # the paper's Table 4 order
CORR_METHODS = ("ours", "untrained", "geometric", "nearest")
PAIR_KINDS = ("deform", "object", "object_dense")
CORR_METRICS = {
    "mean_error_cm": "error (cm)",
    "median_error_cm": "median (cm)",
    "acc_2cm": "acc@2cm",
    "acc_5cm": "acc@5cm",
}
CORR_KEY = re.compile(r"^([^/]+)/([^/]+)/(" + "|".join(CORR_METRICS) + r")$")
TASK_CONFIG_KEYS = ("task", "category", "policy", "init", "ablation")
ADAPT_METHODS = {"before": "w/o FA", "after": "FA"}  # ugm-adapt's summary prefixes
ADAPT_METRICS = {k: v for k, v in CORR_METRICS.items() if k != "median_error_cm"}
ADAPT_CONFIG_KEYS = ("task", "category", "ablation")


@dataclass(frozen=True)
class _TaskResult:
    run: Run
    task: str
    strategy: str | None
    category: str
    policy: str
    init: str
    ablation: str
    success: float  # 0-1
    ci: tuple[float, float] | None  # 0-1
    episodes: int | None
    failed_episodes: int


@dataclass(frozen=True)
class _AdaptResult:
    run: Run
    task: str
    category: str
    ablation: str  # how the adapted checkpoint was trained
    shots: int | None
    metrics: dict[tuple[str, str], float]  # (method, metric) -> value; oracle error too


@dataclass(frozen=True)
class _CorrResult:
    run: Run
    category: str
    ablation: str
    metrics: dict[tuple[str, str, str], float]  # (method, pair kind, metric) -> value


class _Notes:
    """Numbered notes under one table; a cell carries its note's marker, e.g. `62% [1]`."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def cell(self, text: str, where: str, runs: list[Run], *, extra: str = "") -> str:
        """`text` for the newest of `runs` (sorted newest first), with a note marker where
        several runs fill the cell, the shown run is unfinished, or `extra` says something."""
        shown, older = runs[0], runs[1:]
        parts = []
        if older:
            parts.append(
                f"{len(runs)} runs fill this cell; shown: the newest, {_describe(shown)}; "
                f"older: {', '.join(_describe(r) for r in older)}"
            )
        if not shown.finished:
            parts.append(f"run {shown.run_id} has not finished (no exit record)")
        elif shown.exit_code != 0:
            parts.append(f"run {shown.run_id} exited with code {shown.exit_code}")
        if extra:
            parts.append(extra)
        if not parts:
            return text
        self.lines.append(f"[{len(self.lines) + 1}] {where}: {'; '.join(parts)}.")
        return f"{text} [{len(self.lines)}]"


def build_tables(runs: list[Run]) -> dict[str, str]:
    """Builds the report's Markdown sections from offline wandb runs.

    Runs that lack a key a table needs are skipped and listed, with the reason, in the "runs"
    section; runs of other job types are counted there.

    Args:
        runs: runs from `read_run`, in any order.

    Returns:
        Section name -> Markdown (a heading, the table, its source-run count and notes), in
        report order: one section per task with runs ("unfold", "fold", "hang", then other
        tasks), "ablation" (if any ablation runs), "correspondence" (if any eval_corr runs),
        "adaptation" (if any eval_adapt runs) and "runs" (what was read and what was skipped).
    """
    task_results, corr_results, adapt_results, skipped = [], [], [], []
    for run in runs:
        try:
            if run.job_type == "evaluate":
                task_results.append(_task_result(run))
            elif run.job_type == "eval_corr":
                corr_results.append(_corr_result(run))
            elif run.job_type == "eval_adapt":
                adapt_results.append(_adapt_result(run))
        except ValueError as e:
            skipped.append((run, str(e)))
    tables: dict[str, str] = {}
    full = [r for r in task_results if r.ablation == "full"]
    for task in _ordered({r.task for r in full}, TASK_ORDER):
        tables[task] = _task_table(task, [r for r in full if r.task == task])
    ablation_settings = {_setting(r) for r in task_results if r.ablation != "full"}
    if ablation_settings:
        tables["ablation"] = _ablation_table(
            [r for r in task_results if _is_ours(r.policy) and _setting(r) in ablation_settings]
        )
    if corr_results:
        tables["correspondence"] = _correspondence_table(corr_results)
        ordering = _ablation_ordering(corr_results)
        if ordering:
            tables["ablation_ordering"] = ordering
    if adapt_results:
        tables["adaptation"] = _adaptation_table(adapt_results)
    tables["runs"] = _runs_section(runs, task_results, corr_results, adapt_results, skipped)
    return tables


def _is_ours(policy_label: str) -> bool:
    """Whether a row's policy is ours or one of its variants (``ours+mirror``, ``ours+5shot``)."""
    return policy_label.split("+")[0] == "ours"


def _policy_label(config: dict) -> str:
    """The policy's row: ours with the test-time mirror ensemble or with more than one demo of
    the default file is a policy of its own (as its run directory, ``ours_variant_tag``)."""
    shots = config.get("shots")
    return config["policy"] + ours_variant_tag(
        mirror_ensemble=config.get("mirror_ensemble") is True,
        shots=shots if isinstance(shots, int) else None,
    )


def _task_result(run: Run) -> _TaskResult:
    config, summary = run.config, run.summary
    for key in TASK_CONFIG_KEYS:
        if not isinstance(config.get(key), str):
            raise ValueError(f"config[{key!r}] is {config.get(key)!r}, expected a string")
    if config["ablation"] != "full" and config["policy"] != "ours":
        raise ValueError(
            f"ablation {config['ablation']!r} of policy {config['policy']!r}: ablations are "
            "tabulated for policy 'ours' only"
        )
    strategy = config.get("strategy")
    if strategy is not None and not isinstance(strategy, str):
        raise ValueError(f"config['strategy'] is {strategy!r}, expected a string or None")
    ci = None
    if "success_ci_low" in summary or "success_ci_high" in summary:
        ci = (_fraction(summary, "success_ci_low"), _fraction(summary, "success_ci_high"))
    episodes = summary.get("episodes", config.get("episodes"))
    failed = summary.get("failed_episodes")
    return _TaskResult(
        run=run,
        task=config["task"],
        strategy=strategy,
        category=config["category"],
        policy=_policy_label(config),
        init=config["init"],
        ablation=config["ablation"],
        success=_fraction(summary, "success_rate"),
        ci=ci,
        episodes=episodes if isinstance(episodes, int) else None,
        failed_episodes=failed if isinstance(failed, int) and failed > 0 else 0,
    )


def _corr_result(run: Run) -> _CorrResult:
    for key in ("category", "ablation"):
        if not isinstance(run.config.get(key), str):
            raise ValueError(f"config[{key!r}] is {run.config.get(key)!r}, expected a string")
    metrics = {}
    for key in run.summary:
        match = CORR_KEY.match(key)
        if match:
            method, kind, metric = match.groups()
            metrics[(method, kind, metric)] = _metric(run.summary, key, metric)
    if not metrics:
        raise ValueError("summary has no '<method>/<pair_kind>/mean_error_cm|acc_2cm|acc_5cm' key")
    return _CorrResult(run, run.config["category"], run.config["ablation"], metrics)


def _adapt_result(run: Run) -> _AdaptResult:
    for key in ADAPT_CONFIG_KEYS:
        if not isinstance(run.config.get(key), str):
            raise ValueError(f"config[{key!r}] is {run.config.get(key)!r}, expected a string")
    keys = [(m, metric) for m in ADAPT_METHODS for metric in ADAPT_METRICS]
    keys.append(("oracle", "mean_error_cm"))
    metrics = {(m, metric): _metric(run.summary, f"{m}/{metric}", metric) for m, metric in keys}
    shots = run.config.get("shots")
    return _AdaptResult(
        run,
        run.config["task"],
        run.config["category"],
        run.config["ablation"],
        shots if isinstance(shots, int) else None,
        metrics,
    )


def _metric(summary: dict[str, Any], key: str, metric: str) -> float:
    """A correspondence metric: an error in cm (>= 0: a mean or a median) or a share of
    queries (0-1)."""
    if not metric.endswith("_error_cm"):
        return _fraction(summary, key)
    value = _number(summary, key)
    if value < 0:
        raise ValueError(f"summary[{key!r}] is {value}, expected >= 0 cm")
    return value


def _task_table(task: str, results: list[_TaskResult]) -> str:
    inits = _ordered({r.init for r in results} | set(TASK_INITS.get(task, ())), INIT_ORDER)
    categories = _categories(results)
    rows = sorted({(r.policy, r.strategy) for r in results}, key=lambda p: (_is_ours(p[0]), p))
    cells = _group(results, lambda r: ((r.policy, r.strategy), (r.init, r.category)))
    notes = _Notes()
    body = []
    for policy, strategy in rows:
        label = policy if strategy is None else f"{policy} ({strategy})"
        row = [label]
        for init in inits:
            for category in categories:
                found = cells.get(((policy, strategy), (init, category)))
                where = f"{label}, {task} {init} {category}"
                row.append(_success_cell(found, where, notes))
        body.append(row)
    header = ["Policy", *(f"{init} {cat}" for init in inits for cat in categories)]
    return _section(
        f"{task}: success rate (%)",
        "Success rate over each run's episodes, with its confidence interval in brackets; "
        "columns are initial state and garment category. Full method (ablation 'full') only.",
        header,
        body,
        notes,
        f"{_count(results)} `ugm-evaluate` runs (job_type evaluate, task {task})",
    )


def _ablation_table(results: list[_TaskResult]) -> str:
    settings = _ordered({_setting(r) for r in results}, (), key=_setting_sort_key)
    categories = _categories(results)
    # a row per variant of ours (its policy label) and ablation: "ours w/o CD", "ours+5shot (full)"
    rows = [
        (policy, ablation)
        for policy in sorted({r.policy for r in results}, key=lambda p: (p != "ours", p))
        for ablation in _ordered(
            {r.ablation for r in results if r.policy == policy}, (), last=ABLATION_ORDER
        )
    ]
    cells = _group(results, lambda r: (r.policy, r.ablation, (_setting(r), r.category)))
    notes = _Notes()
    body = []
    for policy, ablation in rows:
        label = f"{policy} (full)" if ablation == "full" else f"{policy} {ablation}"
        row = [label]
        for setting in settings:
            for category in categories:
                found = cells.get((policy, ablation, (setting, category)))
                where = f"{label}, {_setting_label(setting)} {category}"
                row.append(_success_cell(found, where, notes))
        body.append(row)
    header = ["Method", *(f"{_setting_label(s)} {c}" for s in settings for c in categories)]
    return _section(
        "Ablations: success rate (%)",
        "Policy 'ours' without cross-object (CO) or cross-deformation (CD) correspondence, "
        "coarse-to-fine refinement (C2F) or few-shot adaptation (FA), against the full method, "
        "on every task setting that has ablation runs.",
        header,
        body,
        notes,
        f"{_count(results)} `ugm-evaluate` runs (job_type evaluate, policy ours)",
    )


def _correspondence_table(results: list[_CorrResult]) -> str:
    # A row is (category, method, ablation): the ablation only tells rows of 'ours' apart, since
    # the reference methods (untrained, geometric) do not depend on how 'ours' was trained.
    row_runs: dict[tuple[str, str, str | None], list[_CorrResult]] = defaultdict(list)
    for result in results:
        for method in {m for m, _, _ in result.metrics}:
            ablation = result.ablation if method == "ours" else None
            row_runs[(result.category, method, ablation)].append(result)
    kinds = _ordered({k for r in results for _, k, _ in r.metrics}, PAIR_KINDS)
    logged = {m for r in results for _, _, m in r.metrics}
    metrics = [m for m in CORR_METRICS if m in logged]  # median only from runs that log it
    notes = _Notes()
    body = []
    for category, method, ablation in sorted(row_runs, key=_corr_row_sort_key):
        found = sorted(row_runs[(category, method, ablation)], key=_newest_first)
        label = method if ablation in (None, "full") else f"{method} {ablation}"
        row = [category, notes.cell(label, f"{category} {label}", [r.run for r in found])]
        for kind in kinds:
            for metric in metrics:
                row.append(_corr_value(metric, found[0].metrics.get((method, kind, metric))))
        body.append(row)
    header = ["Category", "Method", *(f"{k} {CORR_METRICS[m]}" for k in kinds for m in metrics)]
    return _section(
        "Correspondence quality",
        "Mean distance from each query's predicted match to its true match, and the share of "
        "queries within 2 cm and 5 cm, on cross-deformation (deform) and cross-object (object) "
        "pairs. 'ours w/o X' rows come from ablation runs.",
        header,
        body,
        notes,
        f"{_count(results)} `ugm-eval-corr` runs (job_type eval_corr)",
        labels=2,
    )


def _ablation_ordering(results: list[_CorrResult]) -> str | None:
    """Per category with correspondence ablation runs: which variant of 'ours' has the largest
    mean error over all queries, whether the paper's ordering (w/o CD worst) holds, and whether
    the worst stands apart from the others beyond the spread over held-out garments (each run's
    error x geometric's with its 95% interval, ``ours/all/vs_geometric``, when logged)."""
    rows = []
    for category in _ordered({r.category for r in results}, CATEGORIES):
        errors, intervals = {}, {}
        for r in sorted((r for r in results if r.category == category), key=_newest_first):
            value = r.metrics.get(("ours", "all", "mean_error_cm"))
            if value is not None and r.ablation not in errors:  # the newest run of each variant
                errors[r.ablation] = value
                interval = _ratio_interval(r.run.summary, "ours/all/vs_geometric")
                if interval is not None:
                    intervals[r.ablation] = interval
        if len(errors) < 2 or not set(errors) - {"full"}:
            continue
        worst = max(errors, key=errors.get)
        listed = ", ".join(
            _variant_cell(a, errors[a], intervals.get(a)) for a in sorted(errors, key=errors.get)
        )
        holds = "yes" if worst == "w/o CD" else ("not run" if "w/o CD" not in errors else "no")
        if set(errors) <= set(intervals):
            others = max(intervals[a][2] for a in errors if a != worst)
            apart = "yes" if intervals[worst][1] > others else "no: intervals overlap"
        else:
            apart = EMPTY
        rows.append([category, listed, worst, holds, apart])
    if not rows:
        return None
    return _section(
        "Ablation ordering (correspondence)",
        "Mean error (cm) of each variant of 'ours' over all held-out queries, best first, with "
        "its error as a multiple of geometric's and that ratio's 95% interval over the held-out "
        "garments; the paper's Table 4 finds w/o CD the worst. 'apart': the worst variant's "
        "interval lies above every other's, so the ordering is more than the test garments' "
        "spread.",
        ["Category", "ours variants (mean error, cm)", "worst", "w/o CD worst", "apart"],
        rows,
        _Notes(),
        f"{_count(results)} `ugm-eval-corr` runs (job_type eval_corr)",
        labels=5,
    )


def _variant_cell(ablation: str, error: float, interval) -> str:
    """``"w/o CD 9.00"``, with ``" (x0.90 [0.80, 1.00])"`` when the run logged its interval."""
    if interval is None:
        return f"{ablation} {error:.2f}"
    ratio, low, high = interval
    return f"{ablation} {error:.2f} (x{ratio:.2f} [{low:.2f}, {high:.2f}])"


def _ratio_interval(summary: dict[str, Any], key: str) -> tuple[float, float, float] | None:
    """(ratio, low, high) logged under ``key``, ``key_low`` and ``key_high``, or None when the
    run has none of them (runs before 2026-12-23) or they are not finite numbers."""
    values = [summary.get(k) for k in (key, key + "_low", key + "_high")]
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return None
    return values[0], values[1], values[2]


def _adaptation_table(results: list[_AdaptResult]) -> str:
    rows = _group(results, lambda r: (r.category, r.task, r.ablation))
    notes = _Notes()
    body = []
    for category, task, ablation in sorted(
        rows, key=lambda k: (_rank(k[0], CATEGORIES), k[1], _rank(k[2], ABLATION_ORDER[::-1]))
    ):
        found = sorted(rows[(category, task, ablation)], key=_newest_first)
        shown = found[0]
        label = "ours" if ablation == "full" else f"ours {ablation}"
        shots = f"{shown.shots}" if shown.shots is not None else EMPTY
        where = f"{category} {task} {label}"
        row = [category, task, notes.cell(label, where, [r.run for r in found]), shots]
        for method in ADAPT_METHODS:
            for metric in ADAPT_METRICS:
                row.append(_corr_value(metric, shown.metrics[(method, metric)]))
        row.append(_corr_value("mean_error_cm", shown.metrics[("oracle", "mean_error_cm")]))
        body.append(row)
    header = ["Category", "Task", "Trained", "Demos"]
    header += [
        f"{ADAPT_METHODS[m]} {label}" for m in ADAPT_METHODS for label in ADAPT_METRICS.values()
    ]
    header.append("oracle error (cm)")
    return _section(
        "Few-shot adaptation: task points on held-out garments",
        "Distance on the flat garment from the point chosen for each of the task's functional "
        "points (the demonstrations' mean feature matched in the held-out cloud) to its true "
        "place, and the share within 2 cm and 5 cm: the trained checkpoint (w/o FA) and the "
        "same after `ugm-adapt` (FA). oracle: the nearest observed point the camera sees.",
        header,
        body,
        notes,
        f"{_count(results)} `ugm-adapt` runs (job_type eval_adapt)",
        labels=3,
    )


def _corr_row_sort_key(row: tuple[str, str, str | None]) -> tuple:
    category, method, ablation = row
    ablation_rank = _rank(ablation or "full", ("full", *ABLATION_ORDER[:-1]))
    return (_rank(category, CATEGORIES), _rank(method, CORR_METHODS), ablation_rank)


def _runs_section(runs, task_results, corr_results, adapt_results, skipped) -> str:
    tabulated = ("evaluate", "eval_corr", "eval_adapt")
    other = Counter(r.job_type or "(none)" for r in runs if r.job_type not in tabulated)
    adapted = f", {len(adapt_results)} adaptation evaluations" if adapt_results else ""
    lines = [
        "## Runs",
        "",
        f"Read {len(runs)} runs: {len(task_results)} task evaluations{adapted} and "
        f"{len(corr_results)} correspondence evaluations tabulated"
        + (
            "; not tabulated: "
            + ", ".join(f"{n} of job_type {t}" for t, n in sorted(other.items()))
            if other
            else ""
        )
        + ".",
    ]
    if skipped:
        lines += ["", f"Skipped, lacking what a table needs ({len(skipped)}):", ""]
        lines += [f"- {_describe(run)} ({run.job_type}): {why}" for run, why in skipped]
    return "\n".join(lines) + "\n"


def _success_cell(found: list[_TaskResult] | None, where: str, notes: _Notes) -> str:
    if not found:
        return EMPTY
    found = sorted(found, key=_newest_first)
    shown = found[0]
    text = f"{_percent(shown.success)}%"
    if shown.ci is not None:
        text += f" ({_percent(shown.ci[0])}-{_percent(shown.ci[1])})"
    extra = ""
    if shown.failed_episodes:
        of = f" of {shown.episodes}" if shown.episodes is not None else ""
        extra = f"{shown.failed_episodes}{of} episodes failed (summary failed_episodes)"
    return notes.cell(text, where, [r.run for r in found], extra=extra)


def _corr_value(metric: str, value: float | None) -> str:
    if value is None:
        return EMPTY
    return f"{value:.2f}" if metric.endswith("_error_cm") else f"{_percent(value)}%"


def _section(title, caption, header, body, notes: _Notes, source: str, *, labels=1) -> str:
    """A Markdown section: heading, caption, table (the first `labels` columns left-aligned,
    the rest right-aligned), source line and notes."""
    lines = [f"## {title}", "", caption, ""]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("| " + " | ".join(["---"] * labels + ["---:"] * (len(header) - labels)) + " |")
    lines += ["| " + " | ".join(row) + " |" for row in body]
    lines += ["", f"Source: {source}."]
    if notes.lines:
        lines += ["", *(line + "  " for line in notes.lines)]
    return "\n".join(lines) + "\n"


def _setting(r: _TaskResult) -> tuple[str, str | None, str]:
    return (r.task, r.strategy, r.init)


def _setting_label(setting: tuple[str, str | None, str]) -> str:
    task, strategy, init = setting
    return f"{task} {init}" if strategy is None else f"{task} ({strategy}) {init}"


def _setting_sort_key(setting: tuple[str, str | None, str]) -> tuple:
    task, strategy, init = setting
    return (_rank(task, TASK_ORDER), strategy or "", _rank(init, INIT_ORDER))


def _categories(results: list[_TaskResult]) -> list[str]:
    return _ordered({r.category for r in results} | set(CATEGORIES), CATEGORIES)


def _group(results, key) -> dict:
    groups = defaultdict(list)
    for r in results:
        groups[key(r)].append(r)
    return groups


def _ordered(items, first, *, last=(), key=None) -> list:
    """`items` with those in `first` first (in that order), those in `last` last (in that
    order), the rest in between, sorted by `key` (or by their text)."""
    rest = sorted(
        (i for i in items if i not in first and i not in last), key=key or (lambda i: str(i))
    )
    return [i for i in first if i in items] + rest + [i for i in last if i in items]


def _rank(item: str, order: tuple[str, ...]) -> tuple[int, str]:
    return (order.index(item) if item in order else len(order), item)


def _newest_first(result) -> tuple[float, str]:
    return (-result.run.start_time, result.run.run_id)


def _count(results) -> int:
    return len({id(r.run) for r in results})


def _describe(run: Run) -> str:
    when = datetime.fromtimestamp(run.start_time, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    return f"{run.run_id} ({when})"


def _percent(fraction: float) -> str:
    return f"{100 * fraction:.0f}"


def _number(summary: dict[str, Any], key: str) -> float:
    if key not in summary:
        raise ValueError(f"summary has no {key!r} (the run crashed, or is still running)")
    value = summary[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"summary[{key!r}] is {value!r}, expected a finite number")
    return float(value)


def _fraction(summary: dict[str, Any], key: str) -> float:
    value = _number(summary, key)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"summary[{key!r}] is {value}, expected a fraction in [0, 1]")
    return value

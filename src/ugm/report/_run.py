"""One offline wandb run, read back from its `run-<id>.wandb` file: config, history, summary."""

from __future__ import annotations

import json
import os
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path
from typing import Any

from ugm.report._log import RunFileError, iter_payloads

RUN_DIR_PREFIX = "offline-run-"


@dataclass
class Run:
    """What one wandb run logged, as `wandb.init(config=...)`, `wandb.log` and `run.summary` saw it.

    Values come back as wandb stored them, i.e. as JSON: a float with no fractional part
    (`1.0`) reads back as the int `1`, tuples as lists, NaN and infinities as floats.

    Attributes:
        run_id: wandb's run id (the `<id>` of `run-<id>.wandb`).
        path: the `.wandb` file it was read from.
        config: the run's config, nested dicts as logged (wandb's own `_wandb` entry left out).
        summary: the final summary: every summary update applied in order (wandb's own keys
            `_runtime`, `_step`, `_timestamp`, `_wandb` included).
        history: one dict per `wandb.log` step, in order, with wandb's `_step`, `_runtime` and
            `_timestamp`; nested dicts as logged.
        job_type, project, name, group, tags: as given to `wandb.init`.
        start_time: when the run started, seconds since the Unix epoch (UTC).
        exit_code: the exit code `wandb.finish` recorded; None if the run has not finished.
    """

    run_id: str
    path: Path
    _: KW_ONLY
    config: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    job_type: str = ""
    project: str = ""
    name: str = ""
    group: str = ""
    tags: tuple[str, ...] = ()
    start_time: float = 0.0
    exit_code: int | None = None

    @property
    def finished(self) -> bool:
        """Whether the file holds the run's exit record (`wandb.finish` ran)."""
        return self.exit_code is not None


def read_run(path: str | Path) -> Run:
    """Reads one offline wandb run.

    Args:
        path: a `run-<id>.wandb` file, or the `offline-run-*` directory that holds one.

    Returns:
        The run's config, summary and history.

    Raises:
        FileNotFoundError: no such file, or the directory holds no `run-*.wandb`.
        RunFileError: the file is not a wandb run file, is corrupt, or holds no run record.

    Warns:
        TruncatedRunWarning: the file ends in a partial record (a run still being written);
            everything before it is read.
    """
    from wandb.proto import wandb_internal_pb2 as pb  # wandb's own protobuf classes

    path = _run_file(Path(path))
    run = Run(run_id="", path=path)
    has_run_record = False
    for payload in iter_payloads(path):
        record = pb.Record()
        try:
            record.ParseFromString(payload)
        except Exception as e:  # protobuf's DecodeError has no stable import path
            raise RunFileError(f"{path}: a record does not parse as wandb's Record: {e}") from e
        kind = record.WhichOneof("record_type")
        try:
            _add_record(run, kind, record, first_run_record=kind == "run" and not has_run_record)
        except json.JSONDecodeError as e:
            raise RunFileError(
                f"{path}: {kind} record {record.num} holds a non-JSON value: {e}"
            ) from e
        has_run_record |= kind == "run"
    if not has_run_record:
        raise RunFileError(f"{path}: holds no run record (not a run, or cut off at its start)")
    run.config.pop("_wandb", None)
    return run


def _add_record(run: Run, kind: str | None, record: Any, *, first_run_record: bool) -> None:
    """Folds one wandb Record of the given kind into `run`."""
    if kind == "run":
        info = record.run
        if first_run_record:
            run.run_id, run.job_type, run.project = info.run_id, info.job_type, info.project
            run.name, run.group, run.tags = info.display_name, info.run_group, tuple(info.tags)
            run.start_time = info.start_time.seconds + info.start_time.nanos * 1e-9
        _apply(run.config, info.config)
        _apply(run.summary, info.summary)
    elif kind == "config":
        _apply(run.config, record.config)
    elif kind == "summary":
        _apply(run.summary, record.summary)
    elif kind == "history":
        row: dict[str, Any] = {}
        for item in record.history.item:
            _set(row, _item_keys(item), _history_value(item))
        run.history.append(row)
    elif kind == "exit":
        run.exit_code = record.exit.exit_code


def find_runs(root: str | Path) -> list[Path]:
    """Finds offline wandb runs: every `offline-run-*/run-*.wandb` under `root`, at any depth.

    Args:
        root: a directory to search (symlinked directories are not followed), or one run's
            `.wandb` file or `offline-run-*` directory.

    Returns:
        The `.wandb` files, sorted by path.

    Raises:
        ValueError: `root` does not exist.
    """
    root = Path(root)
    if not root.exists():
        raise ValueError(f"runs directory {root} does not exist")
    if root.is_file() or root.name.startswith(RUN_DIR_PREFIX):
        return [_run_file(root)]
    found = []
    for dirpath, dirnames, _ in os.walk(root):
        for name in [d for d in dirnames if d.startswith(RUN_DIR_PREFIX)]:
            dirnames.remove(name)  # a run directory holds no further runs
            found.extend(sorted((Path(dirpath) / name).glob("run-*.wandb")))
    return sorted(found)


def _run_file(path: Path) -> Path:
    if path.is_dir():
        files = sorted(path.glob("run-*.wandb"))
        if len(files) != 1:
            raise FileNotFoundError(
                f"{path}: expected one run-*.wandb file in the run directory, found {len(files)}"
            )
        return files[0]
    if not path.is_file():
        raise FileNotFoundError(f"wandb run file {path} does not exist")
    return path


def _apply(target: dict[str, Any], record: Any) -> None:
    """Applies a ConfigRecord or SummaryRecord (updates, then removals) to `target`."""
    for item in record.update:
        _set(target, _item_keys(item), json.loads(item.value_json))
    for item in record.remove:
        keys = _item_keys(item)
        parent = target
        for key in keys[:-1]:
            parent = parent.get(key)
            if not isinstance(parent, dict):
                break
        else:
            parent.pop(keys[-1], None)


def _item_keys(item: Any) -> list[str]:
    """An item's key path: `nested_key` (a path, possibly of one key) or else `key`."""
    return list(item.nested_key) or [item.key]


def _set(target: dict[str, Any], keys: list[str], value: Any) -> None:
    for key in keys[:-1]:
        child = target.get(key)
        if not isinstance(child, dict):
            child = target[key] = {}
        target = child
    target[keys[-1]] = value


def _history_value(item: Any) -> Any:
    """A history item's value: one of its typed fields where set, else its JSON string."""
    which = item.WhichOneof("value")
    if which is None:
        return json.loads(item.value_json)
    if which == "none":
        return None
    if which == "json":
        return json.loads(item.json)
    return getattr(item, which)

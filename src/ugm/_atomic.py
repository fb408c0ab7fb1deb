"""Atomic file writes: a crash leaves either the old file or the new one, never half of one."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


def write_atomic(path: str | os.PathLike, write: Callable, *, binary: bool = True) -> Path:
    """Calls ``write(f)`` on a temporary file beside ``path``, then renames it onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
        os.chmod(tmp, 0o644)  # mkstemp makes it private
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> Path:
    """Writes ``arrays`` to a compressed .npz (no pickle) at ``path``, atomically."""
    return write_atomic(path, lambda f: np.savez_compressed(f, **arrays))


def plain_json(value):
    """``json.dump``'s ``default``: numpy numbers and arrays as Python numbers and lists."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def write_json(path: str | os.PathLike, obj) -> Path:
    """Writes ``obj`` as indented JSON at ``path`` (numpy values as plain ones), atomically."""
    return write_atomic(
        path, lambda f: json.dump(obj, f, indent=1, default=plain_json), binary=False
    )


def read_meta(data, keys, *, kind: str, source: str, version: int) -> dict:
    """Checks that ``data`` (an open .npz or a dict) holds ``keys`` and a JSON ``meta`` entry of
    format ``version``, and returns the metadata; ``kind`` and ``source`` name it in errors."""
    missing = sorted({"meta", *keys} - set(data.keys()))
    if missing:
        raise ValueError(f"{source} is not a {kind} file: missing {missing}")
    meta = json.loads(str(data["meta"]))
    if meta.get("format_version") != version:
        raise ValueError(
            f"{source} has {kind} format {meta.get('format_version')!r}, this ugm reads {version}"
        )
    return meta

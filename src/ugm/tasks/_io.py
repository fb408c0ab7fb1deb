"""Atomic file writes (tempfile + os.replace) shared by the task package."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


def write_npz(path: str | os.PathLike, **arrays) -> Path:
    """Writes ``arrays`` to ``path`` as a compressed .npz (no pickle), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | os.PathLike, obj) -> Path:
    """Writes ``obj`` to ``path`` as indented JSON, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_state(path: Path) -> tuple[np.ndarray, str] | None:
    """A cached simulator state written as ``write_npz(path, positions=..., failure=...)``:
    ((V, 3) positions, failure reason), or None when there is no such file."""
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        return data["positions"], str(data["failure"])

"""File helpers of the task package; the atomic writes themselves are ``ugm._atomic``'s."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ugm._atomic import save_npz, write_json

__all__ = ["read_state", "write_json", "write_npz"]


def write_npz(path: str | os.PathLike, **arrays) -> Path:
    """Writes ``arrays`` to ``path`` as a compressed .npz (no pickle), atomically."""
    return save_npz(path, arrays)


def read_state(path: Path) -> tuple[np.ndarray, str] | None:
    """A cached simulator state written as ``write_npz(path, positions=..., failure=...)``:
    ((V, 3) positions, failure reason), or None when there is no such file."""
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        return data["positions"], str(data["failure"])

"""Self-play shards: one garment and every state the simulator put it in, in one .npz file.

A shard holds the garment (mesh, template, keypoints, skeleton; keys ``garment/...``) and, for
each of its S states (state 0 is the flat garment), what the top-down camera saw and the
deformed mesh:

- ``points`` (S, N, 3) float32, m: observed points, in the world frame of the garment's sim world.
- ``vertex_ids`` (S, N) int32: the traced mesh vertex of each point.
- ``face_ids`` (S, N) int32 and ``barycentrics`` (S, N, 3) float32: the point's triangle and
  weights, so each point's place on the flat garment is known exactly (``flat_points``).
- ``visible`` (S, V) bool: vertices the camera sees.
- ``positions`` (S, V, 3) float32, m: the mesh in that state.
- ``actions`` (S, 2, 3) float32, m: the pick and place point of the move that led to the state
  (NaN for the flat state), and ``action_kinds`` (S,) str: ``flat``, ``pick_place`` or ``drop``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ugm._atomic import read_meta, save_npz
from ugm.garments import Garment

FORMAT_VERSION = 1
STATE_ARRAYS = {
    "points": np.float32,
    "vertex_ids": np.int32,
    "face_ids": np.int32,
    "barycentrics": np.float32,
    "visible": np.bool_,
    "positions": np.float32,
    "actions": np.float32,
}


@dataclass
class Shard:
    """One garment's self-play states (see the module docstring for the arrays)."""

    garment: Garment
    points: np.ndarray
    vertex_ids: np.ndarray
    face_ids: np.ndarray
    barycentrics: np.ndarray
    visible: np.ndarray
    positions: np.ndarray
    actions: np.ndarray
    action_kinds: list[str]

    def __post_init__(self) -> None:
        S, N = self.points.shape[:2]
        V = self.garment.num_vertices
        expected = {
            "points": (S, N, 3),
            "vertex_ids": (S, N),
            "face_ids": (S, N),
            "barycentrics": (S, N, 3),
            "visible": (S, V),
            "positions": (S, V, 3),
            "actions": (S, 2, 3),
        }
        for name, shape in expected.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise ValueError(f"shard array {name!r} has shape {value.shape}, expected {shape}")
        if len(self.action_kinds) != S:
            raise ValueError(f"shard has {S} states but {len(self.action_kinds)} action kinds")
        if S == 0 or N == 0:
            raise ValueError(f"shard is empty: {S} states of {N} points")

    @property
    def num_states(self) -> int:
        return self.points.shape[0]

    def interpolate(self, values: np.ndarray, state: int, index=None) -> np.ndarray:
        """(N, C) float32 per-vertex ``values`` (V, C) at the observed points of ``state`` (all,
        or those at ``index``), from each point's triangle and barycentric weights."""
        face = self.face_ids[state] if index is None else self.face_ids[state, index]
        bary = self.barycentrics[state] if index is None else self.barycentrics[state, index]
        corners = values[self.garment.faces[face]]  # (N, 3, C)
        return np.einsum("nk,nkc->nc", bary, corners).astype(np.float32)

    def flat_points(self, state: int, index=None) -> np.ndarray:
        """(N, 3) float32 where the observed points of ``state`` lie on the flat garment, m."""
        return self.interpolate(self.garment.vertices, state, index)

    def save(self, path: str | os.PathLike) -> Path:
        """Writes the shard to ``path`` (.npz, no pickle), atomically."""
        arrays = {name: getattr(self, name).astype(dtype) for name, dtype in STATE_ARRAYS.items()}
        meta = {"format_version": FORMAT_VERSION, "action_kinds": list(self.action_kinds)}
        return save_npz(
            path,
            {"meta": np.array(json.dumps(meta)), **arrays, **self.garment.to_arrays("garment/")},
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> Shard:
        """Reads a shard written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"self-play shard {str(path)!r} does not exist")
        with np.load(path, allow_pickle=False) as data:
            meta = read_meta(
                data,
                STATE_ARRAYS,
                kind="self-play shard",
                source=repr(str(path)),
                version=FORMAT_VERSION,
            )
            garment = Garment.from_arrays(data, "garment/", source=repr(str(path)))
            arrays = {name: data[name] for name in STATE_ARRAYS}
        return cls(garment=garment, action_kinds=meta["action_kinds"], **arrays)

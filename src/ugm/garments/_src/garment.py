"""The :class:`Garment` record: a meshed double-layer garment with its annotations."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ugm._atomic import read_meta, save_npz

FORMAT_VERSION = 2  # 2: skeleton entries may be -1 (a place the garment lacks)


@dataclass(eq=False)
class Garment:
    """A garment mesh in its flat rest state, with the annotations learning needs.

    Attributes:
        category: ``"tops"``, ``"dress"`` or ``"trousers"``.
        seed: the seed it was made from.
        shape: the shape parameters (metres; radians for angles), see ``shape_params``.
        vertices: (V, 3) float32 flat rest positions, metres, z up; the back layer lies on the
            table plane z = 0, the front layer ``layer_gap`` above it, seams halfway.
        faces: (F, 3) int32 triangles, outward normals (front faces up, back faces down).
        template: (V, 3) float32 template coordinates: the category's shared frame, x and y in
            [-1, 1] (the same number means the same place on every garment of the category),
            z = +1 on the front layer, -1 on the back, 0 on seams.
        parts: (V,) int32 part label, an index into ``part_names``.
        part_names: the category's part names.
        layer: (V,) int8, 0 = back, 1 = front; seam vertices (on both rims) are 0.
        on_seam: (V,) bool, True where the vertex is shared by both layers' rims.
        keypoints: named vertex indices (e.g. ``"left_shoulder"``); left and right are the
            garment's own, as worn.
        skeleton: (K,) int32 vertex indices, K <= 50, ordered the same way on every garment of
            the category (point i falls at the same template place); -1 where the garment has
            no cloth at that place (the sleeve points of a sleeveless top).
        edge_length: target edge length of the mesh, metres.
        layer_gap: distance between the two layers in the flat state, metres.
        source: where an imported garment came from (``ugm-import``: the file and its sha1);
            empty for a procedural one.
    """

    category: str
    seed: int
    shape: dict[str, float]
    vertices: np.ndarray
    faces: np.ndarray
    template: np.ndarray
    parts: np.ndarray
    part_names: list[str]
    layer: np.ndarray
    on_seam: np.ndarray
    keypoints: dict[str, int]
    skeleton: np.ndarray
    edge_length: float
    layer_gap: float
    source: str = ""

    _ARRAYS = ("vertices", "faces", "template", "parts", "layer", "on_seam", "skeleton")

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    def __repr__(self) -> str:
        return (
            f"Garment({self.category!r}, seed={self.seed}, vertices={len(self.vertices)}, "
            f"faces={len(self.faces)}, edge_length={self.edge_length:.4f})"
        )

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The garment as plain arrays (its metadata as one JSON string), keys ``prefix + name``;
        the inverse of :meth:`from_arrays`. Used by :meth:`save` and by self-play shards."""
        meta = {
            "format_version": FORMAT_VERSION,
            "category": self.category,
            "seed": self.seed,
            "shape": self.shape,
            "part_names": self.part_names,
            "keypoints": self.keypoints,
            "edge_length": self.edge_length,
            "layer_gap": self.layer_gap,
        }
        if self.source:  # procedural garment files stay as they were
            meta["source"] = self.source
        arrays = {prefix + name: getattr(self, name) for name in self._ARRAYS}
        return {prefix + "meta": np.array(json.dumps(meta)), **arrays}

    @classmethod
    def from_arrays(cls, data, prefix: str = "", *, source: str = "arrays") -> Garment:
        """Rebuilds a garment from :meth:`to_arrays` output (or an open .npz); ``source`` names
        it in errors."""
        meta = read_meta(
            {k.removeprefix(prefix): data[k] for k in data.keys() if k.startswith(prefix)},
            cls._ARRAYS,
            kind="garment",
            source=source,
            version=FORMAT_VERSION,
        )
        meta.pop("format_version")
        return cls(**meta, **{name: np.asarray(data[prefix + name]) for name in cls._ARRAYS})

    def save(self, path: str | os.PathLike) -> Path:
        """Writes the garment to ``path`` (.npz, no pickle), atomically."""
        return save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Garment:
        """Reads a garment written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"garment file {str(path)!r} does not exist")
        with np.load(path, allow_pickle=False) as data:
            return cls.from_arrays(data, source=repr(str(path)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Garment):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    def to_trimesh(self):
        """The mesh as a ``trimesh.Trimesh``, vertex colours from the template coordinates."""
        import trimesh

        rgb = template_colors(self.template)
        colors = np.concatenate([rgb, np.ones((len(rgb), 1))], axis=1)
        return trimesh.Trimesh(
            self.vertices.copy(),
            self.faces.copy(),
            vertex_colors=(colors * 255).astype(np.uint8),
            process=False,
        )


def template_colors(template: np.ndarray) -> np.ndarray:
    """(V, 3) RGB in [0, 1] for (V, 3) template coordinates: red = x, green = y, blue = layer."""
    return np.clip((np.asarray(template, dtype=np.float64) + 1.0) / 2.0, 0.0, 1.0)

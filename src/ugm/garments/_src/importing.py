"""``import_garment``: a garment mesh from a file becomes a ugm garment.

Read (``read``), cleaned and seen from the front (``flatten``), its silhouette registered to
the category's reference (``register``), then meshed and annotated exactly as a procedural
garment: a double-layer shell at the simulator's edge length, flat on the table, template
coordinates, keypoints and skeleton from the reference, parts from the reference's.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

from ugm.garments._src.flatten import flat_silhouettes
from ugm.garments._src.garment import Garment
from ugm.garments._src.make import CATEGORIES, DEFAULT_LAYER_GAP, garment_from_outline
from ugm.garments._src.patterns import keypoint_specs
from ugm.garments._src.read import GarmentImportError, metres_per_unit, read_mesh
from ugm.garments._src.register import MAX_FIT, Registration, register

log = logging.getLogger("ugm.garments")

OPENINGS = {"tops": 4, "dress": 4, "trousers": 3}  # neck, hem, 2 cuffs / waist, 2 legs
_STYLE = ("sleeve_length", "body_length", "skirt_length", "leg_length")


@dataclass
class ImportReport:
    """What ``import_garment`` found and did, for a person to read.

    Attributes:
        path: the file.
        metres_per_unit: the scale applied.
        fit: outline fit to the reference, share of its height (smaller is better).
        pattern: the fitted pattern's main lengths, e.g. ``"sleeve_length=0.20, body_length=0.61"``.
        openings: boundary loops of the cleaned mesh (neck, hem, cuffs, ...).
        notes: what the cleaning did.
    """

    path: Path
    metres_per_unit: float
    fit: float
    pattern: str
    openings: int
    notes: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        lines = [
            f"{self.path}: {self.metres_per_unit:g} m per unit, outline fit {self.fit:.3f} "
            f"(limit {MAX_FIT}) to the {self.pattern} pattern, {self.openings} openings",
        ]
        return "\n".join(lines + [f"  {note}" for note in self.notes])


def import_garment(
    path: str | os.PathLike,
    *,
    category: str,
    units: str = "auto",
    resolution: str | float = "default",
    layer_gap: float = DEFAULT_LAYER_GAP,
    check_category: bool = True,
) -> tuple[Garment, ImportReport]:
    """Imports one garment mesh (.obj, .ply, .off, .stl, .glb, .gltf; .usd/.usda/.usdc/.usdz
    with ``usd-core``), worn (3-D) or laid flat, of any size, units and orientation.

    Args:
        path: the file; one garment in it.
        category: ``"tops"``, ``"dress"`` or ``"trousers"``.
        units: ``"auto"`` (the file's declared units, else the one of m, cm, mm that gives a
            garment-sized mesh), ``"m"``, ``"cm"`` or ``"mm"``.
        resolution, layer_gap: as for ``make_garment``.
        check_category: refuse a mesh whose outline does not fit the category.

    Returns:
        The garment (flat rest state, template coordinates, keypoints, skeleton, parts) and
        what was found (``ImportReport``).

    Raises:
        GarmentImportError: naming the file and the problem (missing, unsupported format,
            empty, absurd size, non-manifold beyond repair, several garments, category).
    """
    path = Path(path)
    if category not in CATEGORIES:
        raise GarmentImportError(f"unknown category {category!r}: valid are {list(CATEGORIES)}")
    raw = read_mesh(path)
    scale = metres_per_unit(raw, units, path)
    sil = flat_silhouettes(raw.vertices * scale, raw.faces, path)
    wrong_openings = sil.openings in set(OPENINGS.values()) - {OPENINGS[category]}
    reg, why = _register(category, sil)
    if reg is None or (check_category and (reg.fit > MAX_FIT or wrong_openings)):
        others = {c: _register(c, sil)[0] for c in CATEGORIES if c != category}
        fits = {c: r.fit for c, r in others.items() if r is not None}
        best = min(fits, key=fits.get) if fits else None
        hint = f"; it fits {best} best ({fits[best]:.3f})" if best else ""
        problem = (
            why
            if reg is None
            else (
                f"its outline stays {reg.fit:.3f} of its height from the best {category} pattern "
                f"(limit {MAX_FIT})"
            )
        )
        raise GarmentImportError(
            f"{path}: category {category} does not fit: {problem}{hint}; the mesh has "
            f"{sil.openings} openings where {category} has {OPENINGS[category]}"
        )
    style = ", ".join(f"{k}={reg.shape[k]:.2f}" for k in _STYLE if k in reg.shape)
    digest = hashlib.sha1(path.read_bytes()).hexdigest()
    try:
        garment = garment_from_outline(
            category,
            reg.outline,
            seed=int(digest[:7], 16),
            shape={},
            keypoints=keypoint_specs(category, reg.shape),
            parts=None,
            resolution=resolution,
            layer_gap=layer_gap,
            source=f"{path.name} sha1:{digest[:12]}",
        )
    except RuntimeError as err:  # Triangle could not keep the angle bound on this outline
        raise GarmentImportError(f"{path}: its flat outline cannot be meshed: {err}") from err
    report = ImportReport(path, scale, reg.fit, style, sil.openings, sil.notes)
    log.info("%s", report)
    return garment, report


def _register(category: str, sil) -> tuple[Registration | None, str]:
    """The registration of the silhouettes to ``category``, or None and why not."""
    try:
        return register(category, sil.outline, sil.front), ""
    except ValueError as err:
        return None, str(err)

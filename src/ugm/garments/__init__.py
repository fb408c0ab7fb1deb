"""Procedural garments: flat double-layer meshes with template coordinates, parts, keypoints
and skeletons, for the categories tops, dress and trousers; and garment meshes from files
(``import_garment``, ``ugm-import``) made into the same."""

from ugm.garments._src.garment import FORMAT_VERSION, Garment, template_colors
from ugm.garments._src.importing import ImportReport, import_garment
from ugm.garments._src.make import CATEGORIES, RESOLUTIONS, make_garment, shape_params
from ugm.garments._src.read import SUFFIXES as MESH_SUFFIXES
from ugm.garments._src.read import GarmentImportError
from ugm.garments._src.shapes import ShapeParam

__all__ = [
    "CATEGORIES",
    "FORMAT_VERSION",
    "MESH_SUFFIXES",
    "RESOLUTIONS",
    "Garment",
    "GarmentImportError",
    "ImportReport",
    "ShapeParam",
    "import_garment",
    "make_garment",
    "shape_params",
    "template_colors",
]

"""Procedural garments: flat double-layer meshes with template coordinates, parts, keypoints
and skeletons, for the categories tops, dress and trousers."""

from ugm.garments._src.garment import FORMAT_VERSION, Garment, template_colors
from ugm.garments._src.make import CATEGORIES, RESOLUTIONS, make_garment, shape_params
from ugm.garments._src.shapes import ShapeParam

__all__ = [
    "CATEGORIES",
    "FORMAT_VERSION",
    "RESOLUTIONS",
    "Garment",
    "ShapeParam",
    "make_garment",
    "shape_params",
    "template_colors",
]

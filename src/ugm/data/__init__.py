"""Training data: the garment set of a category (and, with the simulator, self-play shards)."""

from ugm.data.garment_set import SPLITS, GarmentSet, make_garment_set

__all__ = ["SPLITS", "GarmentSet", "make_garment_set"]

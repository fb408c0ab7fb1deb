"""Training data: the garment set of a category (and, with the simulator, self-play shards)."""

from ugm.data.garment_set import SPLITS, GarmentSet, garment_set_from_config, make_garment_set

__all__ = ["SPLITS", "GarmentSet", "garment_set_from_config", "make_garment_set"]

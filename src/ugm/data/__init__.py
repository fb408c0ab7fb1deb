"""Training data: the garment set of a category, its self-play shards and training pairs."""

from ugm.data.garment_set import (
    SPLITS,
    GarmentSet,
    garment_set_from_config,
    make_garment_set,
    with_source,
)
from ugm.data.generate import prepare_data
from ugm.data.selfplay import SelfPlayConfig, SelfPlaySet, generate_selfplay
from ugm.data.shards import Shard

__all__ = [
    "SPLITS",
    "GarmentSet",
    "SelfPlayConfig",
    "SelfPlaySet",
    "Shard",
    "garment_set_from_config",
    "generate_selfplay",
    "make_garment_set",
    "prepare_data",
    "with_source",
]

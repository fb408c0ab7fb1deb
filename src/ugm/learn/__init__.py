"""Learning the correspondence: contrastive losses (and, later, the LightningModule)."""

from ugm.learn.losses import info_nce, weighted_info_nce

__all__ = ["info_nce", "weighted_info_nce"]

"""Learning the correspondence: the LightningModule, its phase callbacks, losses, inference."""

from ugm.learn.descriptor import Descriptor, checkpoint_hparams
from ugm.learn.learner import CorrespondenceLearner
from ugm.learn.losses import cloud_info_nce, info_nce, weighted_info_nce
from ugm.learn.phases import CoarseToFine, CrossDeformation, CrossObject, FewShotAdaptation, Phase

__all__ = [
    "CoarseToFine",
    "CorrespondenceLearner",
    "CrossDeformation",
    "CrossObject",
    "Descriptor",
    "FewShotAdaptation",
    "Phase",
    "checkpoint_hparams",
    "cloud_info_nce",
    "info_nce",
    "weighted_info_nce",
]

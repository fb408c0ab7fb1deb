"""An example ugm plugin: a one-arm diagonal fold, registered as ``fold.diagonal``."""

from ugm.tasks import FoldStep, FoldStrategy

__all__ = ["DIAGONAL"]

DIAGONAL = FoldStrategy(
    name="fold.diagonal",
    categories=("tops", "dress"),
    description="one arm: the left bottom corner onto the right shoulder",
    steps=(FoldStep(("left_hem_corner",), ("right_shoulder",)),),
)

"""ugm's fold strategies, each registered as ``fold.<name>`` (``ugm-evaluate task=fold
strategy=<name>``). Left and right are the garment's own, as worn; places between keypoints are
measured on the garment laid flat.

Tops: ``sleeves-bottom`` (two arms: sleeves in, then bottom up), ``left-right`` (two arms: the
left half over the right), ``thirds`` (two arms: bottom third up, top third down), ``one-arm``
(one arm, four steps: each sleeve in, then each bottom corner up to its shoulder).
Dress: ``dress-bottom-up`` (two arms: hem up to the shoulders). Trousers: ``trousers-left-right``
(two arms: the left leg over the right).
"""

from __future__ import annotations

from ugm.tasks import Between, FoldStep, FoldStrategy

_LEFT_SLEEVE_IN = Between("left_armpit", "right_armpit", 0.35)
_RIGHT_SLEEVE_IN = Between("right_armpit", "left_armpit", 0.35)

SLEEVES_BOTTOM = FoldStrategy(
    name="fold.sleeves-bottom",
    categories=("tops",),
    description="two arms: both sleeves onto the body, then the bottom up to the shoulders",
    steps=(
        FoldStep(("left_sleeve_end", "right_sleeve_end"), (_LEFT_SLEEVE_IN, _RIGHT_SLEEVE_IN)),
        FoldStep(("left_hem_corner", "right_hem_corner"), ("left_shoulder", "right_shoulder")),
    ),
)

LEFT_RIGHT = FoldStrategy(
    name="fold.left-right",
    categories=("tops",),
    description="two arms: the left half (with its sleeve) over the right",
    steps=(FoldStep(("left_shoulder", "left_hem_corner"), ("right_shoulder", "right_hem_corner")),),
)

THIRDS = FoldStrategy(
    name="fold.thirds",
    categories=("tops",),
    description="two arms: the bottom third up, then the top third down over it",
    steps=(
        FoldStep(
            ("left_hem_corner", "right_hem_corner"),
            (
                Between("left_hem_corner", "left_shoulder", 0.67),
                Between("right_hem_corner", "right_shoulder", 0.67),
            ),
        ),
        FoldStep(
            ("left_shoulder", "right_shoulder"),
            (
                Between("left_hem_corner", "left_shoulder", 0.33),
                Between("right_hem_corner", "right_shoulder", 0.33),
            ),
        ),
    ),
)

ONE_ARM = FoldStrategy(
    name="fold.one-arm",
    categories=("tops",),
    description="one arm, step by step: each sleeve in, then each bottom corner to its shoulder",
    steps=(
        FoldStep(("left_sleeve_end",), (_LEFT_SLEEVE_IN,)),
        FoldStep(("right_sleeve_end",), (_RIGHT_SLEEVE_IN,)),
        FoldStep(("left_hem_corner",), ("left_shoulder",)),
        FoldStep(("right_hem_corner",), ("right_shoulder",)),
    ),
)

DRESS_BOTTOM_UP = FoldStrategy(
    name="fold.dress-bottom-up",
    categories=("dress",),
    description="two arms: the hem corners up to the shoulders",
    steps=(FoldStep(("left_hem_corner", "right_hem_corner"), ("left_shoulder", "right_shoulder")),),
)

TROUSERS_LEFT_RIGHT = FoldStrategy(
    name="fold.trousers-left-right",
    categories=("trousers",),
    description="two arms: the left leg over the right (waist and outer hem corners)",
    steps=(
        FoldStep(
            ("left_waist_corner", "left_leg_outer_hem"),
            ("right_waist_corner", "right_leg_outer_hem"),
        ),
    ),
)

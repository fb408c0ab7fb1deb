"""Shape parameters of each garment category: documented real-world ranges and sampling.

Every value is a flat (laid-on-the-table) measurement in metres, or an angle in radians where
the name says ``angle``. The ranges span what a wardrobe holds: tops from tank to long sleeve,
dresses from sleeveless mini to long-sleeved maxi, trousers from shorts to long.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ugm.garments._src.patterns import upper_points


@dataclass(frozen=True)
class ShapeParam:
    """One continuous shape parameter.

    Attributes:
        name: parameter name, a keyword of ``make_garment``.
        low, high: the valid range (metres, or radians for angles).
        doc: what is measured, on the garment laid flat.
        zero_allowed: 0 is also valid and selects a style (e.g. sleeveless), outside [low, high].
        p_zero: probability of drawing 0 when sampling (only with ``zero_allowed``).
    """

    name: str
    low: float
    high: float
    doc: str
    zero_allowed: bool = False
    p_zero: float = 0.0

    def check(self, value: float, category: str) -> float:
        value = float(value)
        if not np.isfinite(value) or not (
            self.low <= value <= self.high or (self.zero_allowed and value == 0.0)
        ):
            valid = f"[{self.low}, {self.high}]" + (" or 0" if self.zero_allowed else "")
            raise ValueError(
                f"{category} shape value {self.name}={value!r} is out of range: valid is {valid} "
                f"({self.doc})"
            )
        return value

    def sample(self, rng: np.random.Generator) -> float:
        if self.zero_allowed and rng.random() < self.p_zero:
            return 0.0
        return float(rng.uniform(self.low, self.high))


def _params(*rows) -> dict[str, ShapeParam]:
    return {row[0]: ShapeParam(*row) for row in rows}


_UPPER = [
    ("chest_width", 0.38, 0.66, "flat width across the body at the armpits"),
    ("shoulder_width", 0.26, 0.62, "flat distance between the two shoulder tips"),
    ("shoulder_drop", 0.015, 0.08, "how far the shoulder tip lies below the neck side point"),
    ("neck_width", 0.12, 0.26, "distance between the two neck side points"),
    ("neck_depth_front", 0.03, 0.18, "front neckline depth below the neck side points"),
    ("neck_depth_back", 0.01, 0.04, "back neckline depth below the neck side points"),
    ("armhole_depth", 0.16, 0.30, "vertical distance from shoulder tip to armpit"),
    ("sleeve_angle", 0.30, 1.05, "angle of the sleeve below horizontal, radians"),
    ("cuff_width", 0.08, 0.22, "flat width of the sleeve opening"),
]

PARAMS: dict[str, dict[str, ShapeParam]] = {
    "tops": _params(
        *_UPPER,
        ("body_length", 0.48, 0.85, "from the neck side point down to the hem"),
        ("hem_flare", -0.03, 0.10, "hem corner's outward offset from the armpit, per side"),
        (
            "sleeve_length",
            0.06,
            0.70,
            "along the sleeve top from shoulder tip to cuff; 0 is sleeveless (tank)",
            True,
            0.2,
        ),
    ),
    "dress": _params(
        *_UPPER,
        ("bodice_length", 0.30, 0.46, "from the neck side point down to the waist"),
        ("waist_width", 0.28, 0.50, "flat width at the waist"),
        ("skirt_length", 0.30, 0.85, "from the waist down to the hem at the side"),
        ("skirt_flare", 0.02, 0.26, "hem corner's outward offset from the waist, per side"),
        ("hem_drop", 0.0, 0.06, "how much lower the hem centre hangs than its corners"),
        (
            "sleeve_length",
            0.06,
            0.62,
            "along the sleeve top from shoulder tip to cuff; 0 is sleeveless",
            True,
            0.35,
        ),
    ),
    "trousers": _params(
        ("waist_width", 0.28, 0.50, "flat width of the waistband"),
        ("hip_ease", 0.02, 0.14, "flat hip width minus waist width"),
        ("hip_depth", 0.08, 0.20, "from the waist down to the widest point of the hip"),
        ("rise", 0.20, 0.34, "from the waist down to the crotch"),
        ("thigh_ease", 0.0, 0.05, "outward reach of the leg at crotch level past the hip"),
        ("leg_length", 0.04, 0.85, "along the leg from crotch level to the hem (shorts to long)"),
        ("hem_width", 0.12, 0.32, "flat width of one leg opening"),
        ("leg_splay", 0.0, 0.14, "outward angle of each leg from vertical, radians"),
    ),
}

# Each rule: (message, predicate on the shape dict). A shape is valid when all hold.
Rule = tuple[str, Callable[[dict[str, float]], bool]]


def _underside(s: dict[str, float]) -> np.ndarray:
    """(2,) the sleeve underside, from the armpit to the cuff bottom, metres."""
    _, _, armpit, _, cuff_bottom = upper_points(s)
    return cuff_bottom - armpit


def _root_width(s: dict[str, float]) -> float:
    """Distance from the armpit to the line of the sleeve top, metres."""
    _, shoulder, armpit, cuff_top, _ = upper_points(s)
    d = (cuff_top - shoulder) / max(s["sleeve_length"], 1e-9)
    rel = armpit - shoulder
    return float(abs(d[0] * rel[1] - d[1] * rel[0]))


def _sleeve_fits(s: dict[str, float]) -> bool:
    _, shoulder, armpit, _, _ = upper_points(s)
    return s["sleeve_length"] == 0.0 or s["cuff_width"] <= 0.95 * np.linalg.norm(armpit - shoulder)


_UPPER_RULES: list[Rule] = [
    (
        "shoulder_width must exceed neck_width by at least 0.08 (two 4 cm shoulder seams)",
        lambda s: s["shoulder_width"] >= s["neck_width"] + 0.08,
    ),
    (
        "shoulder_width may exceed chest_width by at most 0.12 (dropped shoulders)",
        lambda s: s["shoulder_width"] <= s["chest_width"] + 0.12,
    ),
    (
        "a sleeveless garment needs shoulder_width <= chest_width - 0.04 (room for the armhole)",
        lambda s: s["sleeve_length"] > 0.0 or s["shoulder_width"] <= s["chest_width"] - 0.04,
    ),
    (
        "neck_depth_front must be at least neck_depth_back",
        lambda s: s["neck_depth_front"] >= s["neck_depth_back"],
    ),
    ("cuff_width must be at most 0.95 x the sleeve root (shoulder tip to armpit)", _sleeve_fits),
    (
        "the sleeve underside (armpit to cuff) must be at least 0.06 long",
        lambda s: s["sleeve_length"] == 0.0 or np.linalg.norm(_underside(s)) >= 0.06,
    ),
    (
        "the sleeve must be at least 0.07 wide where it meets the body (armpit to sleeve top)",
        lambda s: s["sleeve_length"] == 0.0 or _root_width(s) >= 0.07,
    ),
    (
        "the sleeve must stick out: its cuff bottom at least 0.03 outside the armpit",
        lambda s: s["sleeve_length"] == 0.0 or _underside(s)[0] >= 0.03,
    ),
]

RULES: dict[str, list[Rule]] = {
    "tops": [
        *_UPPER_RULES,
        (
            "neck_depth_front must leave 0.2 of body_length below the neckline",
            lambda s: s["neck_depth_front"] <= s["body_length"] - 0.2,
        ),
        (
            "the armpit must lie at least 0.15 above the hem",
            lambda s: s["shoulder_drop"] + s["armhole_depth"] <= s["body_length"] - 0.15,
        ),
    ],
    "dress": [
        *_UPPER_RULES,
        ("waist_width must be at most chest_width", lambda s: s["waist_width"] <= s["chest_width"]),
        (
            "the armpit must lie at least 0.06 above the waist",
            lambda s: s["shoulder_drop"] + s["armhole_depth"] <= s["bodice_length"] - 0.06,
        ),
        (
            "neck_depth_front must leave 0.08 of bodice_length below the neckline",
            lambda s: s["neck_depth_front"] <= s["bodice_length"] - 0.08,
        ),
    ],
    "trousers": [
        (
            "rise must exceed hip_depth by at least 0.05",
            lambda s: s["rise"] >= s["hip_depth"] + 0.05,
        ),
        (
            "hem_width must leave a 1.5 cm gap between the legs at the hem",
            lambda s: _inner_hem_x(s) >= 0.015,
        ),
        (
            "hem_width may exceed the thigh width by at most 0.06",
            lambda s: s["hem_width"] <= _thigh_width(s) + 0.06,
        ),
    ],
}


def _thigh_width(s: dict[str, float]) -> float:
    return (s["waist_width"] + s["hip_ease"]) / 2 + s["thigh_ease"]


def _inner_hem_x(s: dict[str, float]) -> float:
    centre = _thigh_width(s) / 2
    return (
        centre
        + s["leg_length"] * np.sin(s["leg_splay"])
        - s["hem_width"] / 2 * np.cos(s["leg_splay"])
    )


# The shape every category's template frame is built on: mid-range values, long sleeves.
REFERENCE: dict[str, dict[str, float]] = {
    category: {name: (p.low + p.high) / 2 for name, p in params.items()}
    for category, params in PARAMS.items()
}
REFERENCE["tops"]["sleeve_length"] = 0.55
REFERENCE["dress"]["sleeve_length"] = 0.50


def failed_rules(category: str, shape: dict[str, float]) -> list[str]:
    """Messages of the rules that ``shape`` breaks."""
    return [message for message, holds in RULES[category] if not holds(shape)]

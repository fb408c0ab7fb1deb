"""Flat patterns of each category: outline curves, part labels and keypoint definitions.

Each builder draws the garment's left half (x > 0, the wearer's left when the garment lies
front up, neck towards +y) and mirrors it. The outline's top (neck side points, or the waist)
lies at y = 0; ``make_garment`` centres the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ugm.garments._src.outline import BACK, FRONT, Curve, Outline, bezier, line, smooth_path


@dataclass(frozen=True)
class KeypointSpec:
    """A keypoint as a place on the outline: curve ``curve`` at arc-length fraction ``t``;
    ``layer`` picks the front or back copy on an opening (None on a seam)."""

    name: str
    curve: str
    t: float
    layer: int | None = None


def _rot_down(angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit direction pointing outwards (+x) and ``angle`` below horizontal, and the unit
    normal on its lower side."""
    d = np.array([np.cos(angle), -np.sin(angle)])
    return d, np.array([d[1], -d[0]])


def _mirror_all(outline: Outline, left_names: list[str]) -> list[str]:
    """Adds the mirrored right-side twin of each ``*_left`` curve; returns the twins' names in
    the order they follow each other in a counter-clockwise loop (reverse of ``left_names``)."""
    right = []
    for name in reversed(left_names):
        twin = name.replace("_left", "_right")
        outline.add(outline.curves[name].mirrored(twin))
        right.append(twin)
    for name, pts in list(outline.virtual.items()):
        if name.endswith("_left"):
            outline.virtual[name.replace("_left", "_right")] = (pts * [-1.0, 1.0])[::-1].copy()
    return right


def upper_points(s: dict[str, float]) -> tuple[np.ndarray, ...]:
    """Left neck side, shoulder tip, armpit, cuff top and cuff bottom (metres)."""
    neck_side = np.array([s["neck_width"] / 2, 0.0])
    shoulder = np.array([s["shoulder_width"] / 2, -s["shoulder_drop"]])
    armpit = np.array([s["chest_width"] / 2, -s["shoulder_drop"] - s["armhole_depth"]])
    d, n = _rot_down(s["sleeve_angle"])
    cuff_top = shoulder + s["sleeve_length"] * d
    return neck_side, shoulder, armpit, cuff_top, cuff_top + s["cuff_width"] * n


def upper_body(s: dict[str, float], *, dress: bool) -> Outline:
    """Outline of a top (``dress=False``) or a dress."""
    top = Outline({}, {})
    neck_side, shoulder, armpit, cuff_top, cuff_bottom = upper_points(s)

    # Body side, from the hem corner up to the armpit (a dress passes the waist).
    if dress:
        waist = np.array([s["waist_width"] / 2, -s["bodice_length"]])
        hem_corner = waist + [s["skirt_flare"], -s["skirt_length"]]
        bulge = waist + 0.5 * (hem_corner - waist) + [0.15 * s["skirt_flare"], 0.0]
        top.add(Curve("skirt_side_left", smooth_path([hem_corner, bulge, waist], n=48)))
        top.add(Curve("side_left", smooth_path([waist, armpit], n=24)))
        right_corner = hem_corner * [-1.0, 1.0]
        dip = [0.0, hem_corner[1] - 2 * s["hem_drop"]]
        top.add(Curve("hem", bezier(right_corner, dip, hem_corner, n=64), opening=True))
        side = ["skirt_side_left", "side_left"]
    else:
        hem_corner = np.array([s["chest_width"] / 2 + s["hem_flare"], -s["body_length"]])
        top.add(Curve("side_left", line(hem_corner, armpit)))
        top.add(Curve("hem", line(hem_corner * [-1.0, 1.0], hem_corner), opening=True))
        side = ["side_left"]

    # Sleeve, or an open armhole.
    if s["sleeve_length"] > 0.0:
        top.add(
            Curve("sleeve_under_left", line(armpit, cuff_bottom)),
            Curve("cuff_left", line(cuff_bottom, cuff_top), opening=True),
            Curve("sleeve_top_left", line(cuff_top, shoulder)),
        )
        arm = ["sleeve_under_left", "cuff_left", "sleeve_top_left"]
        top.virtual["armhole_left"] = line(armpit, shoulder)
    else:
        corner = [shoulder[0], armpit[1]]
        top.add(Curve("armhole_left", bezier(armpit, corner, shoulder), opening=True))
        arm = ["armhole_left"]
    top.add(Curve("shoulder_left", line(shoulder, neck_side)))

    # Necklines, a half ellipse each: the front one deeper.
    phi = np.linspace(np.pi / 2, -np.pi / 2, 48)
    for layer, depth in (("front", s["neck_depth_front"]), ("back", s["neck_depth_back"])):
        pts = np.stack([neck_side[0] * np.sin(phi), -depth * np.cos(phi)], axis=-1)
        top.add(Curve(f"neck_{layer}", pts, opening=True))

    left = [*side, *arm, "shoulder_left"]
    right = _mirror_all(top, left)
    top.loops[FRONT] = ["hem", *left, "neck_front", *right]
    top.loops[BACK] = ["hem", *left, "neck_back", *right]
    return top


def trousers(s: dict[str, float]) -> Outline:
    """Outline of a pair of trousers (or shorts)."""
    out = Outline({}, {})
    waist = np.array([s["waist_width"] / 2, 0.0])
    hip = np.array([(s["waist_width"] + s["hip_ease"]) / 2, -s["hip_depth"]])
    thigh_width = hip[0] + s["thigh_ease"]
    crotch = np.array([0.0, -s["rise"]])
    thigh_outer = np.array([thigh_width, -s["rise"]])
    axis = np.array([np.sin(s["leg_splay"]), -np.cos(s["leg_splay"])])
    across = np.array([-axis[1], axis[0]])  # outwards, perpendicular to the leg
    hem_centre = np.array([thigh_width / 2, -s["rise"]]) + s["leg_length"] * axis
    outer_hem = hem_centre + s["hem_width"] / 2 * across
    inner_hem = hem_centre - s["hem_width"] / 2 * across

    path = [outer_hem, thigh_outer, hip, waist]
    out.add(
        Curve("inseam_left", line(crotch, inner_hem)),
        Curve("hem_left", line(inner_hem, outer_hem), opening=True),
        Curve("outseam_left", smooth_path(path, n=96)),
    )
    left = ["inseam_left", "hem_left", "outseam_left"]
    right = _mirror_all(out, left)
    out.add(Curve("waist", line(waist, waist * [-1.0, 1.0]), opening=True))
    loop = ["waist", *right, *left]
    out.loops[FRONT] = loop
    out.loops[BACK] = list(loop)
    return out


def part_labels(category: str, s: dict[str, float], xy: np.ndarray) -> np.ndarray:
    """(V,) int part label of each (V, 2) flat position (outline frame, before centring)."""
    x, y = np.abs(xy[:, 0]), xy[:, 1]
    side = (xy[:, 0] < 0).astype(np.int64)  # 0 = left, 1 = right
    if category == "trousers":
        leg = y < -s["rise"]
        return np.where(leg, 1 + side, 0)
    labels = np.zeros(len(xy), dtype=np.int64)
    if s["sleeve_length"] > 0.0:  # the sleeve is the quad armpit, cuff bottom, cuff top, shoulder
        _, shoulder, armpit, cuff_top, cuff_bottom = upper_points(s)
        quad = shapely.Polygon([armpit, cuff_bottom, cuff_top, shoulder])
        sleeve = shapely.contains_xy(quad.buffer(1e-6), x, y)
        labels[sleeve] = PART_NAMES[category].index("left_sleeve") + side[sleeve]
    if category == "dress":
        labels[(labels == 0) & (y < -s["bodice_length"])] = PART_NAMES["dress"].index("skirt")
    return labels


PART_NAMES: dict[str, list[str]] = {
    "tops": ["torso", "left_sleeve", "right_sleeve"],
    "dress": ["bodice", "skirt", "left_sleeve", "right_sleeve"],
    "trousers": ["hips", "left_leg", "right_leg"],
}


def keypoint_specs(category: str, s: dict[str, float]) -> list[KeypointSpec]:
    """Where each named keypoint lies on this garment's outline."""
    K = KeypointSpec
    if category == "trousers":
        return [
            K("left_waist_corner", "waist", 0.0),
            K("right_waist_corner", "waist", 1.0),
            K("waist_front_center", "waist", 0.5, FRONT),
            K("waist_back_center", "waist", 0.5, BACK),
            K("crotch", "inseam_left", 0.0),
            K("left_leg_inner_hem", "hem_left", 0.0),
            K("left_leg_hem_center", "hem_left", 0.5, FRONT),
            K("left_leg_outer_hem", "hem_left", 1.0),
            K("right_leg_outer_hem", "hem_right", 0.0),
            K("right_leg_hem_center", "hem_right", 0.5, FRONT),
            K("right_leg_inner_hem", "hem_right", 1.0),
        ]
    if s["sleeve_length"] > 0.0:  # cuff middle, and halfway along the sleeve top
        arm = [
            K("left_sleeve_end", "cuff_left", 0.5, FRONT),
            K("right_sleeve_end", "cuff_right", 0.5, FRONT),
            K("left_sleeve_middle", "sleeve_top_left", 0.5),
            K("right_sleeve_middle", "sleeve_top_right", 0.5),
        ]
    else:  # sleeveless: the top of the armhole stands in for the sleeve end
        arm = [
            K("left_sleeve_end", "armhole_left", 0.85, FRONT),
            K("right_sleeve_end", "armhole_right", 0.15, FRONT),
            K("left_sleeve_middle", "armhole_left", 0.5, FRONT),
            K("right_sleeve_middle", "armhole_right", 0.5, FRONT),
        ]
    common = [
        K("left_shoulder", "shoulder_left", 0.0),
        K("right_shoulder", "shoulder_right", 1.0),
        K("left_neck_side", "shoulder_left", 1.0),
        K("right_neck_side", "shoulder_right", 0.0),
        K("neck_front_center", "neck_front", 0.5, FRONT),
        K("neck_back_center", "neck_back", 0.5, BACK),
        K("left_armpit", "side_left", 1.0),
        K("right_armpit", "side_right", 0.0),
        *arm,
        K("left_hem_corner", "hem", 1.0),
        K("right_hem_corner", "hem", 0.0),
    ]
    if category == "dress":
        return [
            *common,
            K("left_waist", "side_left", 0.0),
            K("right_waist", "side_right", 1.0),
            K("skirt_hem_center", "hem", 0.5, FRONT),
        ]
    return [*common, K("hem_center", "hem", 0.5, FRONT)]


def build_outline(category: str, s: dict[str, float]) -> Outline:
    outline = trousers(s) if category == "trousers" else upper_body(s, dress=category == "dress")
    outline.check_closed()
    return outline

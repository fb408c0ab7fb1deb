"""``hang``: hang the garment on a rack (paper Section 5).

Pick the demonstrated point, lift it above the rod, carry it over, lower it behind until about
``drape`` of the garment's length hangs there, release, settle, and wait on until the garment
is at rest (every particle slower than the simulator's ``settle_speed``), at most ``rest_time``
more. Success: no particle touches the table, the garment is held by the rod, and it hangs by
the demonstrated point: that point ends within ``hang_point_bar`` of the rod's axis (a garment
slides on the rod until the place it hangs by catches on top; grasped elsewhere it hangs by
that place, the demonstrated point far below; docs/benchmarks.md, "What holds a garment on the
rod"). The authors' rule asks the
garment's top point to end within about 0.5 m of the rod.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ugm.tasks import Episodes, Outcome, Primitive, Stage, Task
from ugm.tasks.task import flat_vertex

HANG_POINT = {
    "tops": "neck_back_center",
    "dress": "neck_back_center",
    "trousers": "waist_back_center",
}


@dataclass(frozen=True)
class Hang(Task):
    """Hang on the rack's rod.

    Attributes:
        clearance: how far above the rod the grasped point passes, m.
        drape: fraction of the garment's flat length lowered behind the rod.
        contact_tol: a particle below this height touches the table, m.
        hold_tol: a particle within the rod radius plus this of the rod's axis rests on it, m.
        hang_point_bar: the demonstrated point ends at most this far from the rod's axis, m.
        rest_time: (``Task``'s) here 4 s, so that a garment sliding off the rod is judged
            once it has fallen (tops slide off for 2-2.5 s), not while it still passes the rod.
    """

    clearance: float = 0.15
    drape: float = 0.5
    contact_tol: float = 0.01
    hold_tol: float = 0.03
    hang_point_bar: float = 0.2
    rest_time: float = 4.0

    summary_metrics: ClassVar[dict[str, str]] = {
        "hang_rate": "held",
        "table_contact_rate": "touching_table",
        "mean_lowest_point": "min_z",
        "mean_hang_point_to_rod": "hang_point_to_rod",
        "mean_rest_speed": "rest_speed",
    }

    def stages(self, category: str) -> tuple[Stage, ...]:
        self.check_category(category)
        return (Stage("pick", {"hang_point": HANG_POINT[category]}),)

    def act(self, episodes: Episodes, stage_index: int, points, scores):
        return episodes.sim.hang(
            points[:, :1], clearance=self.clearance, drape=self.drape, active=episodes.active.copy()
        )

    def primitive(
        self, category: str, stage_index: int, points, scores, *, sim_config=None
    ) -> Primitive:
        """``hang``: grasp ``pick0``, pass ``clearance`` above the rod, lower ``drape`` of the
        garment's length behind it; ``params`` has the rack (table frame, m) when known."""
        self.check_category(category)
        params: dict = {"clearance": self.clearance, "drape": self.drape}
        rack = None if sim_config is None else sim_config.rack
        if rack is not None:
            params["rack"] = dataclasses.asdict(rack)
        return Primitive("hang", {"pick0": np.asarray(points, dtype=np.float64)[0]}, params)

    def judge(self, episodes: Episodes) -> list[Outcome]:
        from ugm.sim import metrics

        rack = episodes.sim.config.rack
        ends = [np.array((s * rack.rod_length / 2, rack.rod_y, rack.rod_height)) for s in (-1, 1)]
        out = []
        speeds = episodes.rest_speeds()
        for q, garment, speed in zip(
            episodes.sim.positions(), episodes.garments, speeds, strict=True
        ):
            point = q[flat_vertex(HANG_POINT[garment.category], garment)]
            check = metrics.hang_check(
                q,
                rod_start=ends[0],
                rod_end=ends[1],
                rod_radius=rack.rod_radius,
                contact_tol=self.contact_tol,
                hold_tol=self.hold_tol,
            )
            # the demonstrated point's distance to the rod's axis (along x, so the nearest
            # point of the axis is the point clipped to its ends), m
            to_rod = float(np.linalg.norm(point - np.clip(point, *ends)))
            by_point = to_rod <= self.hang_point_bar
            reason = check.reason
            if check.success and not by_point:
                reason = (
                    f"hangs by another place: {HANG_POINT[garment.category]} ends {to_rod:.3f} m "
                    f"from the rod's axis (bar {self.hang_point_bar} m)"
                )
            values = {
                "held": float(check.held_by_rod),
                "touching_table": float(check.touching_table),
                "min_z": check.min_z,
                "hang_point_to_rod": to_rod,
                "rest_speed": speed,  # the fastest particle's speed when judged, m/s
            }
            out.append(Outcome(check.success and by_point, values, reason))
        return out

    def success_rule(self) -> str:
        return (
            f"success: no particle below {self.contact_tol} m (the table) and some particle within "
            f"the rod radius + {self.hold_tol} m of the rod's axis, and the demonstrated point "
            f"within {self.hang_point_bar} m of the rod's axis; {self.judged_when()}"
        )


HANG = Hang(
    name="hang",
    categories=("tops", "dress", "trousers"),
    init_kinds=("RAND", "FLING"),
    description="pick the demonstrated point, carry it over the rack's rod, release",
    needs_rack=True,
)

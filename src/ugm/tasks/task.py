"""What a task is: its stages of demonstrated points, how chosen points become simulator actions,
and its success rule; and the batch of episodes a task runs on (one per simulator world).

A task never picks points itself: at each stage a policy chooses observed points (indices into
the camera's point cloud) for the stage's named points, and the task turns their positions into
a primitive of :class:`ugm.sim.GarmentSim`. The names carry a ground-truth definition (a keypoint
of the garment, or a place between two), which the oracle policy and demonstrations use.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:
    from ugm.garments import Garment
    from ugm.sim import ActionResult, GarmentSim, Observation

__all__ = ["Between", "Episodes", "Outcome", "Policy", "Primitive", "Stage", "Task", "flat_xy"]


@dataclass(frozen=True)
class Between:
    """The place a fraction ``t`` of the way from keypoint ``a`` to keypoint ``b`` on the flat
    garment (t = 0 is ``a``, t = 1 is ``b``)."""

    a: str
    b: str
    t: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.t <= 1.0:
            raise ValueError(f"Between({self.a!r}, {self.b!r}, t={self.t!r}): t must be in [0, 1]")

    def __str__(self) -> str:
        return f"{self.t:g} of the way from {self.a} to {self.b}"


Ref = str | Between
"""A ground-truth place on a garment: a keypoint name or a :class:`Between`."""


def flat_xy(ref: Ref, garment: Garment) -> np.ndarray:
    """(2,) float64 position of ``ref`` on the garment laid flat (x, y), metres.

    Raises:
        KeyError: a keypoint the garment does not have (the message lists those it has).
    """
    names = [ref] if isinstance(ref, str) else [ref.a, ref.b]
    for name in names:
        if name not in garment.keypoints:
            raise KeyError(
                f"{garment.category} has no keypoint {name!r}: valid are {sorted(garment.keypoints)}"
            )
    flat = garment.vertices[:, :2].astype(np.float64)
    if isinstance(ref, str):
        return flat[garment.keypoints[ref]]
    return (1.0 - ref.t) * flat[garment.keypoints[ref.a]] + ref.t * flat[garment.keypoints[ref.b]]


def flat_vertex(ref: Ref, garment: Garment) -> int:
    """The vertex nearest to ``ref`` on the flat garment (either layer)."""
    if isinstance(ref, str):
        flat_xy(ref, garment)  # checks the name
        return garment.keypoints[ref]
    d = np.linalg.norm(garment.vertices[:, :2] - flat_xy(ref, garment), axis=1)
    return int(np.argmin(d))


@dataclass(frozen=True)
class Stage:
    """One decision of a task: the named points a policy chooses at once, from one observation.

    Attributes:
        name: e.g. ``"grasp_pairs"`` or ``"step1"``.
        points: point name -> its ground-truth place (a keypoint name or a :class:`Between`), in
            the order the policy returns them.
    """

    name: str
    points: dict[str, Ref]

    @property
    def point_names(self) -> tuple[str, ...]:
        return tuple(self.points)


@dataclass
class Primitive:
    """What one stage's chosen points become, for a robot: the simulator primitive the task
    runs on them, with its points and settings.

    Attributes:
        name: ``"pick_place"``, ``"fling"``, ``"hang"``, or ``"points"`` (a task that says no
            more than its chosen points).
        points: name -> (3,) float64 position in the table frame, m (z up, the table at z = 0),
            e.g. ``pick0``, ``place0``; every one is one of the stage's chosen points.
        params: the primitive's other settings (JSON values; lengths in m, speeds in m/s).
    """

    name: str
    points: dict[str, np.ndarray]
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class Outcome:
    """How one episode ended.

    Attributes:
        success: the task's success rule held.
        metrics: named numbers (metres, fractions), e.g. ``{"coverage": 0.91}``.
        reason: one line saying why it succeeded or not.
        error: why the episode failed to run (empty when it ran).
    """

    success: bool
    metrics: dict[str, float] = field(default_factory=dict)
    reason: str = ""
    error: str = ""


class Policy(Protocol):
    """Chooses observed points for a stage's named points, one world at a time."""

    name: str

    def select(
        self, episodes: Episodes, world: int, stage_index: int, stage: Stage, obs: Observation
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returns (P,) int64 indices into ``obs.points`` (one per stage point, in order) and
        (P,) float32 scores (higher: the policy is surer of that point)."""
        ...


class Episodes:
    """A batch of episodes run together, one per world of one :class:`ugm.sim.GarmentSim`.

    Args:
        sim: the simulator; world ``w`` holds episode ``w`` of the batch.
        category: garment category of every world.
        seeds: (W,) episode seeds (initial states and random policies draw from them).
        observe_points: points per observation.
        cache_dir: where tasks may cache results that depend only on the garment and settings
            (e.g. a fold's target state); None keeps them in memory only.

    Attributes:
        active: (W,) bool, worlds still acting (an episode that is done or failed stops).
        failures: per world, why its episode failed ("" while it has not).
        info: per world, what the task wants kept in the episode's record (JSON values).
    """

    def __init__(
        self,
        sim: GarmentSim,
        *,
        category: str,
        seeds,
        observe_points: int = 10_000,
        cache_dir=None,
    ) -> None:
        self.sim = sim
        self.garments = sim.garments
        self.category = category
        self.seeds = [int(s) for s in seeds]
        if len(self.seeds) != sim.world_count:
            raise ValueError(f"seeds must have one entry per world ({sim.world_count})")
        self.observe_points = int(observe_points)
        self.cache_dir = cache_dir
        W = sim.world_count
        self.active = np.ones(W, dtype=bool)
        self.failures = [""] * W
        self.info: list[dict[str, Any]] = [{} for _ in range(W)]
        self.observers: list = []
        """Called as ``observer(stage_index, stage, world, obs, indices, scores)`` after each
        choice (e.g. to record a demonstration)."""
        self._observations = 0

    @property
    def world_count(self) -> int:
        return self.sim.world_count

    def rest_speeds(self) -> list[float]:
        """Per world, its fastest particle's speed now, m/s (what a judge reports as
        ``rest_speed``: how still the garment was when judged)."""
        return [float(np.linalg.norm(v, axis=1).max()) for v in self.sim.velocities()]

    def fail(self, world: int, reason: str) -> None:
        """Marks world ``world``'s episode failed (the first reason is kept) and stops it."""
        if not self.failures[world]:
            self.failures[world] = reason
        self.active[world] = False

    def observe(self) -> list[Observation]:
        """A fresh top-down observation of every world (a new sampling seed each call)."""
        self._observations += 1
        return self.sim.observe(self.observe_points, seed=self._observations)

    def choose(self, stage_index: int, stage: Stage, policy: Policy):
        """Observes, lets ``policy`` choose the stage's points in each active world.

        Returns:
            (W, P, 3) float64 chosen positions (m; an inactive world's are its first particle's,
            unused) and (W, P) float64 scores. A world whose policy raises fails with the reason.
        """
        observations = self.observe()
        positions = self.sim.positions()
        P = len(stage.points)
        points = np.repeat(np.stack([q[0] for q in positions])[:, None], P, axis=1)
        points = points.astype(np.float64)
        scores = np.zeros((self.world_count, P))
        for w in np.flatnonzero(self.active):
            obs = observations[w]
            try:
                if len(obs.points) == 0:
                    raise ValueError("the camera sees no cloth")
                indices, s = policy.select(self, int(w), stage_index, stage, obs)
                indices = np.asarray(indices, dtype=np.int64)
                if indices.shape != (P,) or indices.min() < 0 or indices.max() >= len(obs.points):
                    raise ValueError(
                        f"policy returned indices {indices.tolist()}: want {P} indices in "
                        f"[0, {len(obs.points)})"
                    )
            except Exception as err:
                self.fail(
                    int(w), f"{policy.name} policy at {stage.name}: {type(err).__name__}: {err}"
                )
                continue
            points[w] = obs.points[indices]
            scores[w] = np.asarray(s, dtype=np.float64)
            for observer in self.observers:
                observer(stage_index, stage, int(w), obs, indices, scores[w])
        return points, scores

    def check(self, results: list[ActionResult], what: str) -> None:
        """Fails every active world whose action did not run, with its reason."""
        for w in np.flatnonzero(self.active):
            if not results[w].valid:
                self.fail(int(w), f"{what}: {results[w].reason}")


@dataclass(frozen=True)
class Task:
    """A downstream task. Subclasses are frozen dataclasses; their fields are the task's
    settings (``ugm-evaluate task.params.NAME=value`` sets them through :meth:`configure`).

    Attributes:
        name: the name it is registered under (entry point of group ``ugm.tasks``).
        categories: garment categories it is defined for.
        init_kinds: initial-state kinds it is evaluated from (see ``ugm.tasks.INIT_KINDS``).
        description: one line for ``ugm-tasks``.
        needs_rack: its simulator needs the hanging rack.
        rest_time: after the last action the judge waits until every garment is at rest (its
            particles slower than the simulator's ``settle_speed``), at most this long, s; 0
            judges the state the last primitive's own settling left (``sim.settle_frames``).
    """

    name: str = ""
    categories: tuple[str, ...] = ()
    init_kinds: tuple[str, ...] = ()
    description: str = ""
    needs_rack: bool = False
    rest_time: float = 0.0

    summary_metrics: ClassVar[dict[str, str]] = {}
    """Summary key -> per-episode metric averaged into it (e.g. ``mean_coverage``)."""

    _FIXED: ClassVar[tuple[str, ...]] = ("name", "categories", "init_kinds", "needs_rack")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rest_time) and self.rest_time >= 0.0):
            raise ValueError(
                f"task {self.name!r} rest_time must be a finite number >= 0 s, "
                f"got {self.rest_time!r}"
            )

    def configure(self, **params) -> Task:
        """A copy with the given settings changed; unknown or fixed names raise ValueError."""
        settable = [f.name for f in dataclasses.fields(self) if f.name not in self._FIXED]
        unknown = sorted(set(params) - set(settable))
        if unknown:
            raise ValueError(
                f"task {self.name!r} has no setting(s) {unknown}: valid are {sorted(settable)}"
            )
        return dataclasses.replace(self, **params)

    def check_category(self, category: str) -> None:
        if category not in self.categories:
            raise ValueError(
                f"task {self.name!r} is not defined for category {category!r}: valid are "
                f"{list(self.categories)}"
            )

    # ---------------------------------------------------------------- what subclasses define
    def stages(self, category: str) -> tuple[Stage, ...]:
        """The decisions of one episode, in order; a demonstration records each."""
        raise NotImplementedError

    def act(self, episodes: Episodes, stage_index: int, points, scores) -> list[ActionResult]:
        """Turns the chosen (W, P, 3) points (and (W, P) scores) of stage ``stage_index`` into
        one simulator primitive for the active worlds."""
        raise NotImplementedError

    def judge(self, episodes: Episodes) -> list[Outcome]:
        """Applies the success rule to every world's final state."""
        raise NotImplementedError

    def primitive(
        self, category: str, stage_index: int, points, scores, *, sim_config=None
    ) -> Primitive:
        """What :meth:`act` would run on one world's chosen points of stage ``stage_index``:
        ``points`` (P, 3) m and ``scores`` (P,), in the order of the stage's points;
        ``sim_config`` (a ``SimConfig``) gives the settings the simulator would use.

        This default names the chosen points only (primitive ``"points"``); ugm's tasks
        override it."""
        stage = self.stages(category)[stage_index]
        named = dict(zip(stage.point_names, np.asarray(points, dtype=np.float64), strict=True))
        return Primitive("points", named)

    def success_rule(self) -> str:
        """The success rule in words, with its numbers."""
        raise NotImplementedError

    # ------------------------------------------------------------------------- shared parts
    def judged_when(self) -> str:
        """When :meth:`judge` reads the state, in words (for :meth:`success_rule`)."""
        if self.rest_time == 0.0:
            return "judged when the last primitive's settling ends"
        return f"judged once at rest, at most {self.rest_time} s after the last settling"

    def rest(self, episodes: Episodes) -> int:
        """Waits after the last action, before :meth:`judge`, until every garment is at rest,
        at most ``rest_time``; returns the frames stepped (the evaluation harness calls it)."""
        if self.rest_time == 0.0:
            return 0
        sim = episodes.sim
        return sim.settle(max_frames=math.ceil(self.rest_time / sim.config.frame_dt))

    def rollout(self, episodes: Episodes, policy: Policy) -> None:
        """Runs the stages in order: observe, choose, act (tasks with loops override it)."""
        for k, stage in enumerate(self.stages(episodes.category)):
            if not episodes.active.any():
                return
            points, scores = episodes.choose(k, stage, policy)
            if not episodes.active.any():
                return
            results = self.act(episodes, k, points, scores)
            episodes.check(results, stage.name)

    def summary(self, outcomes: list[Outcome]) -> dict[str, float]:
        """Means of :attr:`summary_metrics` over the episodes that report them."""
        out = {}
        for key, metric in self.summary_metrics.items():
            values = [o.metrics[metric] for o in outcomes if metric in o.metrics]
            out[key] = float(np.mean(values)) if values else float("nan")
        return out

"""Seeded initial states, made in the simulator and cached, so that every policy starts from
the very same states.

Kinds:

- ``FLAT``: the garment laid flat, turned about the vertical by a seeded angle of up to
  ``flat_yaw_deg`` and shifted by up to ``flat_shift``: laid down again for each episode, as a
  robot's trials are (with both 0 every episode of a garment would be the very same state,
  and a deterministic simulator would repeat its outcome).
- ``RAND``: ``rand_moves`` random one-arm pick-and-place moves from flat.
- ``DROP``: lifted by a random point to ``drop_height`` and dropped.
- ``FLING``: a ``RAND`` state, then the ``unfold`` task with the oracle policy (at most
  ``fling_steps`` flings): a realistic "after unfolding" state.

A state depends only on the garment, the kind, its options, the simulator settings and the
episode's seed (never on the policy or on the world it runs in). With a cache directory each
state is stored once (``<cache>/<kind>/<key>.npz``) and restored from there afterwards.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ugm.tasks._io import read_state, write_npz
from ugm.tasks.task import Episodes

__all__ = ["INIT_KINDS", "InitialOptions", "garment_key", "make_initial_states", "sim_key"]

INIT_KINDS = ("FLAT", "RAND", "DROP", "FLING")
_FLAT_STREAM = 0x464C4154  # "FLAT": the FLAT placement's own stream of an episode's seed


@dataclass(frozen=True)
class InitialOptions:
    """Settings of the initial-state kinds.

    Attributes:
        rand_moves: random pick-and-place moves of ``RAND`` (and before ``FLING``).
        drop_height: how high ``DROP`` lifts the garment, m.
        fling_steps: at most this many oracle flings for ``FLING``.
        flat_yaw_deg: ``FLAT`` turns the garment about the vertical through its centre by an
            angle drawn uniformly from +-this, degrees.
        flat_shift: ``FLAT`` shifts the garment on the table by up to this, m (uniform over
            the disc).
    """

    rand_moves: int = 3
    drop_height: float = 1.5
    fling_steps: int = 1
    flat_yaw_deg: float = 10.0
    flat_shift: float = 0.05

    def __post_init__(self) -> None:
        if not (isinstance(self.rand_moves, int) and self.rand_moves >= 1):
            raise ValueError(f"initial rand_moves must be an int >= 1, got {self.rand_moves!r}")
        if not self.drop_height > 0:
            raise ValueError(f"initial drop_height must be > 0 m, got {self.drop_height!r}")
        if not (isinstance(self.fling_steps, int) and self.fling_steps >= 1):
            raise ValueError(f"initial fling_steps must be an int >= 1, got {self.fling_steps!r}")
        if not 0.0 <= self.flat_yaw_deg <= 180.0:
            raise ValueError(
                f"initial flat_yaw_deg must be in [0, 180] degrees, got {self.flat_yaw_deg!r}"
            )
        if not 0.0 <= self.flat_shift <= 1.0:
            raise ValueError(f"initial flat_shift must be in [0, 1] m, got {self.flat_shift!r}")


def garment_key(garment) -> str:
    """A short hash of a garment's mesh (same mesh, same key)."""
    h = hashlib.sha1()
    for a in (garment.vertices, garment.faces):
        h.update(np.ascontiguousarray(a).tobytes())
    return f"{garment.category}-{garment.seed}-{h.hexdigest()[:10]}"


def sim_key(sim_config) -> str:
    """A short hash of every simulator setting."""
    text = json.dumps(asdict(sim_config), sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def make_initial_states(
    episodes: Episodes, kind: str, *, options: InitialOptions | None = None, cache_dir=None
) -> None:
    """Puts every world of ``episodes`` into its seeded initial state of ``kind``; a world whose
    state could not be made fails with the reason.

    Raises:
        ValueError: an unknown kind.
    """
    if kind not in INIT_KINDS:
        raise ValueError(f"unknown initial state {kind!r}: valid are {list(INIT_KINDS)}")
    options = options or InitialOptions()
    sim = episodes.sim
    sim.reset()
    if kind == "FLAT":
        if options.flat_yaw_deg == 0 and options.flat_shift == 0:
            return  # the rest state itself, bit for bit: turning it by 0 about its centre
            # moves it by float rounding (2e-8 m), and a fold's outcome turns on that
        sim.set_positions(
            [
                _laid_flat(q, seed, options)
                for q, seed in zip(sim.positions(), episodes.seeds, strict=True)
            ]
        )
        return
    relevant = {
        "RAND": {"rand_moves": options.rand_moves},
        "DROP": {"drop_height": options.drop_height},
        "FLING": asdict(options) | {"observe_points": episodes.observe_points},
    }[kind]
    keys = [
        hashlib.sha1(
            json.dumps(
                [kind, relevant, sim_key(sim.config), garment_key(g), seed], sort_keys=True
            ).encode()
        ).hexdigest()[:16]
        for g, seed in zip(episodes.garments, episodes.seeds, strict=True)
    ]
    paths = [None if cache_dir is None else Path(cache_dir) / kind / f"{k}.npz" for k in keys]
    cached = [read_state(p) if p is not None else None for p in paths]
    if any(c is None for c in cached):
        made = _make(episodes, kind, options)
        q = sim.positions()
        for w, path in enumerate(paths):
            if cached[w] is None:
                cached[w] = (q[w], made[w])
                if path is not None:
                    write_npz(path, positions=q[w], failure=np.array(made[w]))
    # every world starts from its stored positions at rest, whether just made or cached
    sim.set_positions([c[0] for c in cached])
    for w, (_, reason) in enumerate(cached):
        if reason:
            episodes.fail(w, f"initial state {kind}: {reason}")


def _laid_flat(rest: np.ndarray, seed: int, options: InitialOptions) -> np.ndarray:
    """The flat garment ``rest`` ((V, 3), m) turned about the vertical through its centre and
    shifted on the table, both drawn from ``seed`` (``InitialOptions.flat_yaw_deg``,
    ``flat_shift``)."""
    rng = np.random.default_rng([seed, _FLAT_STREAM])
    yaw = np.deg2rad(rng.uniform(-options.flat_yaw_deg, options.flat_yaw_deg))
    shift = options.flat_shift * np.sqrt(rng.uniform())  # uniform over the disc
    heading = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    centre = rest[:, :2].mean(axis=0)
    out = rest.copy()
    out[:, :2] = (rest[:, :2] - centre) @ np.array([[c, s], [-s, c]]) + centre
    out[:, :2] += shift * np.array([np.cos(heading), np.sin(heading)])
    return out


def _make(episodes: Episodes, kind: str, options: InitialOptions) -> list[str]:
    """Makes the states in the simulator; returns per world why it failed ("" if it did not)."""
    sim, seeds = episodes.sim, episodes.seeds
    if kind == "DROP":
        results = sim.drop(height=options.drop_height, seed=seeds)
        return [r.reason if not r.valid else "" for r in results]
    results = sim.random_deform(options.rand_moves, seed=seeds)
    failures = [r.reason if not r.valid else "" for r in results]
    if kind == "FLING":
        from ugm.tasks.policies import OraclePolicy
        from ugm.tasks.registry import load_task

        unfold = load_task("unfold", max_flings=options.fling_steps)
        flinging = Episodes(
            sim, category=episodes.category, seeds=seeds, observe_points=episodes.observe_points
        )
        for w, reason in enumerate(failures):
            if reason:
                flinging.fail(w, reason)
        unfold.rollout(flinging, OraclePolicy())
        failures = flinging.failures
    return list(failures)

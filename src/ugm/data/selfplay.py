"""Self-play data: the simulator deforms each garment from flat by random moves, the camera looks.

Per garment, state 0 is the flat garment and each later state follows one move from the state
before it: a random one-arm pick-and-place of a keypoint (``GarmentSim.random_deform``, the
paper's self-play) or, with probability ``drop_probability``, a drop from a random height. After
every move the top-down camera records the garment. One shard per garment (``ugm.data.shards``).

Garments are simulated ``worlds`` at a time in one ``GarmentSim`` (on a GPU, many), each world
at its own pace (``GarmentSim.play``): a world whose move has settled is observed and starts its
next move while the others still move, so no world waits for the slowest (``recycle``). Each
garment draws its moves from its own generator (``[seed, garment seed]``), so its data does not
depend on which garments share its simulator. On the CPU ``workers`` processes share the
garments (Warp runs one CPU thread per process). A shard is written atomically when its garment
is done; a rerun skips garments whose shard exists.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ugm._atomic import write_json
from ugm.data.garment_set import SPLITS, GarmentSet, split_paths
from ugm.data.shards import Shard
from ugm.garments import Garment

log = logging.getLogger("ugm.data")

SCHEME = 3  # how self-play draws its moves; data made under another scheme is not reused
# (3: a world starting a move no longer sends the other worlds' grippers back along their paths)


@dataclass(frozen=True)
class SelfPlayConfig:
    """How self-play deforms and observes each garment.

    Attributes:
        states: moves per garment; the shard holds ``states + 1`` states (the flat one first).
        held_out_states: moves per val and test garment; ``None``: ``states``. With few
            moves per training garment (more garments for the same simulation) the held-out
            garments can keep enough moves for pairs between two deformed states.
        points: observed points per state.
        drop_probability: chance that a move is a drop instead of a pick-and-place.
        drop_height: (low, high) drop heights, m.
        worlds: garments simulated at once in one simulator.
        workers: processes (each with its own simulator); use 1 on a GPU.
        recycle: a world starts its next move as soon as its own has settled; ``False``
            waits until every world's move has settled (lockstep, for comparison).
        seed: base seed of the moves and the camera sampling.
        part, parts: this run makes garments ``part``, ``part + parts``, ... of each split
            only, so ``parts`` runs (e.g. a Hydra multirun over ``part``, one per machine)
            share the work on disjoint garments and fill the same data set.
    """

    states: int = 20
    held_out_states: int | None = None
    points: int = 10000
    drop_probability: float = 0.1
    drop_height: tuple[float, float] = (0.3, 0.6)
    worlds: int = 1
    workers: int = 1
    recycle: bool = True
    seed: int = 0
    part: int = 0
    parts: int = 1

    def __post_init__(self) -> None:
        for name in ("states", "points", "worlds", "workers", "parts"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"self-play {name} must be an int >= 1, got {value!r}")
        held_out = self.held_out_states
        if held_out is not None and (not isinstance(held_out, int) or held_out < 1):
            raise ValueError(
                f"self-play held_out_states must be null or an int >= 1, got {held_out!r}"
            )
        if not isinstance(self.recycle, bool):
            raise ValueError(f"self-play recycle must be true or false, got {self.recycle!r}")
        if not 0 <= self.part < self.parts:
            raise ValueError(f"self-play part must be in [0, parts={self.parts}), got {self.part}")
        if not 0.0 <= self.drop_probability <= 1.0:
            raise ValueError(
                f"self-play drop_probability must be in [0, 1], got {self.drop_probability}"
            )
        low, high = self.drop_height
        if not 0.0 < low <= high:
            raise ValueError(
                f"self-play drop_height must be (low, high) with 0 < low <= high, got {self.drop_height}"
            )

    def moves(self, split: str) -> int:
        """Moves per garment of ``split`` ("train", "val" or "test")."""
        if split == "train" or self.held_out_states is None:
            return self.states
        return self.held_out_states

    @classmethod
    def from_dict(cls, values: dict) -> SelfPlayConfig:
        names = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown self-play setting(s) {unknown}: valid are {sorted(names)}")
        values = dict(values)
        if "drop_height" in values:
            values["drop_height"] = tuple(values["drop_height"])
        return cls(**values)


@dataclass(frozen=True)
class SelfPlaySet:
    """Shard paths of a category, by split (the garment set's split)."""

    directory: Path
    splits: dict[str, list[Path]]

    def load(self, split: str) -> list[Shard]:
        return [Shard.load(path) for path in split_paths(self.splits, split)]


def generate_selfplay(
    garment_set: GarmentSet,
    *,
    root: str | os.PathLike,
    sim_config: dict,
    config: SelfPlayConfig,
    splits: tuple[str, ...] = SPLITS,
    progress: bool = True,
) -> SelfPlaySet:
    """Makes (or finds) one shard per garment of ``garment_set`` under ``root``.

    The shard directory is named by a hash of everything that shapes the data (the garment
    set, ``sim_config`` less its device, ``config`` less worlds and workers), so changing any of
    it makes a new data set and rerunning the same one resumes it. With ``config.parts > 1``
    only this part's garments are made, and the returned set lists the shards that exist.

    Args:
        garment_set: the garments (``ugm.data.make_garment_set``).
        root: cache directory of self-play data sets.
        sim_config: the simulator settings (the Hydra ``sim`` group as plain dicts).
        config: how to deform and observe.
        splits: which splits to generate.
        progress: show a progress bar (samples/s: one sample is one move, settled and observed).
    """
    shaping = {
        "scheme": SCHEME,
        "garments": garment_set.name,
        "sim": {k: v for k, v in sim_config.items() if k != "device"},
        "selfplay": {
            k: v
            for k, v in asdict(config).items()
            if k not in ("worlds", "workers", "recycle", "part", "parts")
            and not (k == "held_out_states" and v is None)  # data sets made before it stay
        },
    }
    digest = hashlib.sha1(json.dumps(shaping, sort_keys=True).encode()).hexdigest()[:10]
    directory = Path(root) / f"{garment_set.name}-{digest}"
    write_json(directory / "config.json", shaping)
    shard_splits = {
        split: [directory / split / path.name for path in garment_set.splits[split]]
        for split in splits
    }
    todo = [  # (garment file, shard file, moves)
        (garment, shard, config.moves(split))
        for split in splits
        for i, (garment, shard) in enumerate(
            zip(garment_set.splits[split], shard_splits[split], strict=True)
        )
        if i % config.parts == config.part and not shard.exists()
    ]
    batches = [todo[i : i + config.worlds] for i in range(0, len(todo), config.worlds)]
    bar = tqdm(
        total=sum(moves for *_, moves in todo),
        desc="self-play",
        unit="sample",
        disable=not progress,
    )
    if config.workers == 1 or len(batches) <= 1:
        for batch in batches:
            _simulate_batch(batch, sim_config, config, progress=bar.update)
    else:
        spawn = multiprocessing.get_context("spawn")  # Warp and CUDA do not survive a fork
        with ProcessPoolExecutor(config.workers, mp_context=spawn) as pool:
            futures = {pool.submit(_simulate_batch, b, sim_config, config): b for b in batches}
            for future in as_completed(futures):
                future.result()
                bar.update(sum(moves for *_, moves in futures[future]))
    bar.close()
    if config.parts > 1:
        shard_splits = {k: [p for p in v if p.exists()] for k, v in shard_splits.items()}
    return SelfPlaySet(directory, shard_splits)


def _simulate_batch(
    batch: list[tuple[Path, Path, int]], sim_config: dict, config: SelfPlayConfig, *, progress=None
) -> dict:
    """Runs self-play on one batch of (garment file, shard file, moves) in one simulator and
    writes their shards; ``progress(n)`` is told of every n moves done. Returns what it did:
    ``frames`` simulated, ``moves`` made, ``build_s`` and ``play_s`` (seconds building the
    simulator, then playing)."""
    from ugm.sim import GarmentSim  # imported here: worker processes start from scratch

    garments = [Garment.load(garment_path) for garment_path, *_ in batch]
    moves_wanted = [moves for *_, moves in batch]
    start = time.perf_counter()
    sim = GarmentSim(garments, config=sim_config)
    build_s = time.perf_counter() - start
    rngs = [np.random.default_rng([config.seed, g.seed]) for g in garments]
    states: list[list[tuple]] = [[] for _ in garments]  # per world: (observation, q, action, kind)
    moves_made = [0] * len(garments)
    kinds = [""] * len(garments)

    def observe(w: int, action: np.ndarray, kind: str) -> None:
        [observation] = sim.observe(config.points, seed=int(rngs[w].integers(2**31)), worlds=[w])
        if len(observation.points):
            states[w].append((observation, sim.positions()[w], action, kind))

    def next_move(w: int):
        if moves_made[w] == moves_wanted[w] or sim.diverged[w]:
            return None
        moves_made[w] += 1
        rng = rngs[w]
        if rng.random() < config.drop_probability:
            kinds[w] = "drop"
            return sim.drop_move(w, height=float(rng.uniform(*config.drop_height)), rng=rng)
        kinds[w] = "pick_place"
        return sim.random_pick_place_move(w, rng=rng)

    def on_settled(w: int, result) -> None:
        if progress is not None:
            progress(1)
        if not result.valid:
            log.warning(
                "garment %d, move %d (%s): %s",
                garments[w].seed,
                moves_made[w],
                kinds[w],
                result.reason,
            )
            return
        observe(w, np.stack([result.pick[0], result.place[0]]), kinds[w])

    start = time.perf_counter()
    for w in range(len(garments)):
        observe(w, np.full((2, 3), np.nan, dtype=np.float32), "flat")
    frames = sim.play(next_move, on_settled, lockstep=not config.recycle)
    play_s = time.perf_counter() - start
    if progress is not None:  # moves a diverged world never made
        progress(sum(moves_wanted) - sum(moves_made))
    for w, (garment, (_, shard_path, _)) in enumerate(zip(garments, batch, strict=True)):
        observed = states[w]
        Shard(
            garment=garment,
            points=np.stack([o.points for o, *_ in observed]),
            vertex_ids=np.stack([o.vertex_ids for o, *_ in observed]),
            face_ids=np.stack([o.face_ids for o, *_ in observed]),
            barycentrics=np.stack([o.barycentrics for o, *_ in observed]),
            visible=np.stack([o.visible for o, *_ in observed]),
            positions=np.stack([p for _, p, _, _ in observed]),
            actions=np.stack([a for *_, a, _ in observed]),
            action_kinds=[k for *_, k in observed],
        ).save(shard_path)
    return {"frames": frames, "moves": sum(moves_made), "build_s": build_s, "play_s": play_s}

"""``ugm-generate``: a category's garments and their self-play shards, driven by Hydra.

    ugm-generate category=tops garments=200 states=20
    ugm-generate category=dress experiment=cpu
    ugm-generate -m category=tops data.selfplay.part=0,1,2,3 data.selfplay.parts=4
        # a Hydra multirun: four runs on disjoint garments of one data set (with a launcher
        # plugin such as hydra-submitit-launcher they run on four machines)

``ugm-train`` runs the same stage first, so this is for making data ahead of training (e.g. on
many machines). Everything is cached by its config and resumes after an interruption.
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ugm.data.garment_set import GarmentSet, garment_set_from_config
from ugm.data.selfplay import SelfPlayConfig, SelfPlaySet, generate_selfplay

log = logging.getLogger("ugm.data")


def prepare_data(cfg: DictConfig, *, progress: bool = True) -> tuple[GarmentSet, SelfPlaySet]:
    """The garment set and the self-play shards the config asks for, made if missing.

    Reads ``cfg.category``, ``cfg.data`` (``garments``, ``selfplay``), ``cfg.sim`` and
    ``cfg.paths.data_dir``; an optional top-level ``garments`` / ``states`` overrides the
    train garment count / the moves per garment.
    """
    counts = OmegaConf.to_container(cfg.data.garments, resolve=True)
    if cfg.get("garments") is not None:
        counts["train"] = cfg.garments
    garment_set = garment_set_from_config(cfg, counts=counts, progress=progress)
    selfplay = OmegaConf.to_container(cfg.data.selfplay, resolve=True)
    if cfg.get("states") is not None:
        selfplay["states"] = cfg.states
    config = SelfPlayConfig.from_dict(selfplay)
    sim_config = OmegaConf.to_container(cfg.sim, resolve=True)
    data = generate_selfplay(
        garment_set,
        root=Path(cfg.paths.data_dir) / "selfplay",
        sim_config=sim_config,
        config=config,
        progress=progress,
    )
    log.info(
        "self-play data: %s (%s garments; %d states each, val and test %d)",
        data.directory,
        ", ".join(f"{k} {len(v)}" for k, v in data.splits.items()),
        config.moves("train") + 1,
        config.moves("test") + 1,
    )
    return garment_set, data


def main() -> None:
    from ugm import conf

    conf.run("generate", lambda cfg, run_dir: prepare_data(cfg))


if __name__ == "__main__":
    main()

"""``ugm-train``: the pipeline for one category, driven by the Hydra config in ``conf/``.

    ugm-train category=tops
    ugm-train category=dress experiment=smoke data.garments.train=16

Stages run in order and cache their outputs: the garment set (here), then self-play data,
training and evaluation as those parts of ugm land.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

log = logging.getLogger("ugm.train")

CONF_DIR = Path(os.environ.get("UGM_CONF", Path(__file__).resolve().parents[2] / "conf"))


def run(cfg: DictConfig, run_dir: Path) -> dict:
    """Runs the pipeline stages that exist; returns what each produced."""
    from ugm.data import garment_set_from_config
    from ugm.garments.cli import draw_grid

    garment_set = garment_set_from_config(cfg)
    log.info(
        "garment set: %s (%s)",
        garment_set.directory,
        ", ".join(f"{k} {len(v)}" for k, v in garment_set.splits.items()),
    )
    preview = draw_grid(garment_set.load("train")[:9], run_dir / "garments.png")
    log.info("garment picture: %s", preview)
    return {"garment_set": str(garment_set.directory), "garments_png": str(preview)}


def main() -> None:
    if not (CONF_DIR / "train.yaml").is_file():
        raise SystemExit(f"ugm-train: no config at {CONF_DIR}/train.yaml (set UGM_CONF)")

    @hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
    def _main(cfg: DictConfig) -> None:
        run_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
        log.info("ugm-train %s, run directory %s", cfg.category.name, run_dir)
        run(cfg, run_dir)

    _main()


if __name__ == "__main__":
    main()

"""ugm's Hydra configs, shipped inside the package: every console script finds them as
``pkg://ugm.conf`` wherever ugm is installed (a wheel, an editable checkout), from any directory.

    @ugm.conf.main("train")                        # hydra.main over these configs
    def _main(cfg): ...
    ugm.conf.run("evaluate", job)                  # a console script: job(cfg, run_dir)
    cfg = ugm.conf.compose("evaluate", ["task=fold", "strategy=thirds"])   # from Python

Runs write under the current directory (``paths.root_dir``: ``UGM_ROOT`` or ``.``), never here.
``UGM_CONF=DIR`` replaces these configs by a directory of one's own. Installed packages add
config groups and options (e.g. a fold strategy's own ``task`` config) by naming a package of
configs in the entry-point group ``ugm.conf``; the Hydra search-path plugin
``hydra_plugins.ugm_conf`` appends each to the search path, after ugm's own, so a plugin adds
options but never replaces ugm's.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path

__all__ = ["CONF_DIR", "CONF_GROUP", "CONF_PACKAGE", "compose", "config_path", "main", "run"]

CONF_PACKAGE = "ugm.conf"
"""The package holding ugm's configs (``pkg://ugm.conf``)."""

CONF_GROUP = "ugm.conf"
"""Entry-point group of packages that add configs: ``name = "my_package.conf"``."""

CONF_DIR = Path(os.environ.get("UGM_CONF") or Path(__file__).parent).resolve()
"""The directory of the primary configs: this package's, or ``UGM_CONF``."""

VERSION_BASE = "1.3"


def config_path() -> str:
    """``hydra.main``'s ``config_path``: ``pkg://ugm.conf``, or the ``UGM_CONF`` directory.

    Raises:
        SystemExit: ``UGM_CONF`` names a directory without ugm's configs.
    """
    custom = os.environ.get("UGM_CONF")
    if not custom:
        return f"pkg://{CONF_PACKAGE}"
    if not (Path(custom) / "train.yaml").is_file():
        raise SystemExit(f"UGM_CONF={custom!r} holds no train.yaml: unset it to use ugm's configs")
    return str(CONF_DIR)


def main(config_name: str):
    """``hydra.main`` over ugm's configs, for a console script's entry function."""
    import hydra

    return hydra.main(config_path=config_path(), config_name=config_name, version_base=VERSION_BASE)


def run(
    config_name: str,
    job: Callable,
    *,
    errors: tuple[type[BaseException], ...] = (ValueError, FileNotFoundError),
) -> None:
    """A console script over the config ``config_name``: Hydra composes the command line and
    makes the run directory, then ``job(cfg, run_dir)`` runs. An error of a type in ``errors``
    (bad input: its message names the input and what is wrong) is logged without a traceback
    and exits with status 2."""
    import hydra

    @main(config_name)
    def _main(cfg) -> None:
        run_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
        try:
            job(cfg, run_dir)
        except errors as err:
            logging.getLogger("ugm").error("%s", err)
            raise SystemExit(2) from err

    _main()


def compose(config_name: str, overrides: list[str] | tuple[str, ...] = ()):
    """The composed config ``config_name`` with ``overrides`` (``key=value``), as a console
    script would see it (no run directory is made)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir, initialize_config_module

    if os.environ.get("UGM_CONF"):
        init = initialize_config_dir(config_dir=config_path(), version_base=VERSION_BASE)
    else:
        init = initialize_config_module(config_module=CONF_PACKAGE, version_base=VERSION_BASE)
    with init:
        return hydra_compose(config_name, overrides=list(overrides))

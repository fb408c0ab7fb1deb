"""Hydra search-path plugin of ugm: the config packages that installed packages name in the
entry-point group ``ugm.conf`` join the search path of ugm's own configs (``ugm.conf``).

A plugin package ships its configs as package data and registers them in its pyproject.toml::

    [project.entry-points."ugm.conf"]
    my-plugin = "my_plugin.conf"        # a package with e.g. task/my_fold.yaml

Each is appended after ugm's configs (first match wins, so a plugin adds options, never
replaces ugm's), and only to searches that include ugm's configs: other Hydra apps in the
environment are left alone.
"""

from __future__ import annotations

from importlib import metadata

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin

__all__ = ["UgmConfSearchPathPlugin"]


class UgmConfSearchPathPlugin(SearchPathPlugin):
    """Appends ``pkg://<package>`` for every entry point of group ``ugm.conf``."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        from ugm.conf import CONF_DIR, CONF_GROUP, CONF_PACKAGE

        ugm_paths = {f"pkg://{CONF_PACKAGE}", str(CONF_DIR), f"file://{CONF_DIR}"}
        if not any(element.path in ugm_paths for element in search_path.get_path()):
            return
        seen = set()
        for ep in sorted(metadata.entry_points(group=CONF_GROUP), key=lambda e: e.name):
            path = f"pkg://{ep.value}"
            if path in seen:  # one distribution found twice on sys.path
                continue
            seen.add(path)
            package = ep.dist.metadata["Name"] if ep.dist is not None else ep.name
            search_path.append(provider=f"{CONF_GROUP}:{package}", path=path)

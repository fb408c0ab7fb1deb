"""The task registry: the entry-point group ``ugm.tasks``.

Any installed package registers tasks in its ``pyproject.toml``::

    [project.entry-points."ugm.tasks"]
    "fold.zigzag" = "my_package.strategies:ZIGZAG"

The value names a :class:`ugm.tasks.Task` instance. Listing reads package metadata only; a
task's module is imported when that task is selected. ugm's own tasks (``src/ugm_tasks``)
register the same way. Fold strategies are named ``fold.<strategy>``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata

__all__ = ["GROUP", "DuplicateTaskError", "TaskEntry", "installed_tasks", "load_task", "task_id"]

GROUP = "ugm.tasks"


class DuplicateTaskError(ValueError):
    """Two installed packages register the same task name."""


@dataclass(frozen=True)
class TaskEntry:
    """One registered task, as its package's metadata declares it (nothing imported).

    Attributes:
        name: the task name, e.g. ``"unfold"`` or ``"fold.thirds"``.
        value: ``"module:attribute"`` of the task object.
        package: the distribution that registers it, e.g. ``"ugm"``.
        version: that distribution's version.
    """

    name: str
    value: str
    package: str
    version: str

    def load(self):
        """Imports the task's module and returns the task (checked)."""
        from ugm.tasks.task import Task

        task = metadata.EntryPoint(self.name, self.value, GROUP).load()
        if not isinstance(task, Task):
            raise TypeError(
                f"task {self.name!r} of package {self.package!r} ({self.value}) is a "
                f"{type(task).__name__}, not a ugm.tasks.Task"
            )
        if task.name != self.name:
            raise ValueError(
                f"task {self.value} of package {self.package!r} is registered as {self.name!r} "
                f"but calls itself {task.name!r}"
            )
        return task


def installed_tasks() -> dict[str, TaskEntry]:
    """Every registered task by name, sorted; reads metadata only.

    Raises:
        DuplicateTaskError: two packages register one name (the message names both).
    """
    found: dict[str, TaskEntry] = {}
    for ep in metadata.entry_points(group=GROUP):
        dist = ep.dist
        entry = TaskEntry(
            ep.name,
            ep.value,
            dist.metadata["Name"] if dist is not None else "<unknown package>",
            dist.version if dist is not None else "",
        )
        old = found.get(ep.name)
        if old is not None and old != entry:
            raise DuplicateTaskError(
                f"task {ep.name!r} is registered twice: by package {old.package!r} "
                f"({old.value}) and by package {entry.package!r} ({entry.value}); "
                "uninstall one of them"
            )
        found[ep.name] = entry
    return dict(sorted(found.items()))


def task_id(name: str, strategy: str | None = None) -> str:
    """The registered name for ``task=name strategy=strategy``: ``fold`` with a strategy is
    ``fold.<strategy>``; anything else is ``name`` itself.

    Raises:
        ValueError: ``fold`` without a strategy (the message lists the installed ones), or a
            strategy given for a task that has none.
    """
    if name == "fold":
        if not strategy:
            strategies = [n.split(".", 1)[1] for n in installed_tasks() if n.startswith("fold.")]
            raise ValueError(f"task=fold needs strategy=NAME: installed are {strategies}")
        return f"fold.{strategy}"
    if strategy:
        raise ValueError(f"strategy={strategy!r} is only for task=fold, not task={name!r}")
    return name


def load_task(name: str, **params):
    """The task registered as ``name``, with ``params`` applied (:meth:`Task.configure`).

    Only that task's module is imported.

    Raises:
        ValueError: no such task (the message lists the installed ones), duplicates, or
            unknown settings.
    """
    entries = installed_tasks()
    if name not in entries:
        raise ValueError(f"unknown task {name!r}: installed are {list(entries)}")
    task = entries[name].load()
    return task.configure(**params) if params else task

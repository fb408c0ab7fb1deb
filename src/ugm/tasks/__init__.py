"""Downstream tasks as plugins, their policies, demonstrations and the evaluation harness.

Tasks are found through the entry-point group ``ugm.tasks`` (:func:`installed_tasks`,
:func:`load_task`); ugm's own (``unfold``, ``hang``, ``fold.*``) live in the ``ugm_tasks``
package and register the same way. A task declares its stages of demonstrated points, how chosen
points become simulator actions and its success rule (:class:`Task`); a fold strategy is just a
:class:`FoldStrategy` value.
"""

from ugm.tasks.demos import Demo, DemoSet, DemoStage, record_demos
from ugm.tasks.fold import FoldStep, FoldStrategy
from ugm.tasks.harness import evaluate, wilson_interval
from ugm.tasks.initial import INIT_KINDS, InitialOptions, make_initial_states
from ugm.tasks.policies import (
    POLICIES,
    OraclePolicy,
    OursPolicy,
    RandomPolicy,
    ablation_label,
    make_policy,
    ours_variant_tag,
)
from ugm.tasks.registry import (
    GROUP,
    DuplicateTaskError,
    TaskEntry,
    installed_tasks,
    load_task,
    task_id,
)
from ugm.tasks.task import Between, Episodes, Outcome, Policy, Primitive, Stage, Task, flat_xy

__all__ = [
    "GROUP",
    "INIT_KINDS",
    "POLICIES",
    "Between",
    "Demo",
    "DemoSet",
    "DemoStage",
    "DuplicateTaskError",
    "Episodes",
    "FoldStep",
    "FoldStrategy",
    "InitialOptions",
    "OraclePolicy",
    "OursPolicy",
    "Outcome",
    "Policy",
    "Primitive",
    "RandomPolicy",
    "Stage",
    "Task",
    "TaskEntry",
    "ablation_label",
    "evaluate",
    "flat_xy",
    "installed_tasks",
    "load_task",
    "make_initial_states",
    "make_policy",
    "ours_variant_tag",
    "record_demos",
    "task_id",
    "wilson_interval",
]

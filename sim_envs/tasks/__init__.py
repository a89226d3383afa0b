"""The tasks: one task file each (env, geometry, `TASK` spec) and one entry below.

Adding a task: write `sim_envs/tasks/<name>.py` with an `ImpedanceEnv` subclass and a `TaskSpec` named `TASK`
(docs/tasks.md walks through it), then add the module to `_ENTRIES`. Every tool reads the registry
(`sim_envs.tasks.registry`): `seq2seq-dataset record --env <name>`, `seq2seq-eval --env <name>`,
`lerobot-eval --env.type=<name>`, `seq2seq-replay`, `seq2seq-demo`, bench/ and experiments/.
"""

from sim_envs.tasks import door_open, snap_on
from sim_envs.tasks.registry import (
    Metric,
    TaskSpec,
    all_tasks,
    get_task,
    make_registered_env,
    on_register,
    register_task,
    task_names,
    task_of_env,
)

_ENTRIES = (door_open, snap_on)  # the registry: one line per task
for _module in _ENTRIES:
    register_task(_module.TASK)

DoorOpenEnv = door_open.DoorOpenEnv
SnapOnEnv = snap_on.SnapOnEnv

__all__ = [
    "DoorOpenEnv",
    "Metric",
    "SnapOnEnv",
    "TaskSpec",
    "all_tasks",
    "get_task",
    "make_registered_env",
    "on_register",
    "register_task",
    "task_names",
    "task_of_env",
]

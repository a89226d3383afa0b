"""The task look-up: a task name (a command's `--env`, a dataset's or a checkpoint's task) to its registry
entry (`sim_envs.tasks.TaskSpec`), with the one error every command shows for a name that is not a task, and
the task a recorded dataset is from."""

from __future__ import annotations

import json
from pathlib import Path

from dataset_tools import schema
from sim_envs.tasks import TaskSpec, all_tasks, get_task, task_names


class TaskError(ValueError):
    """A name that is not a task of the registry; the message lists the tasks."""


def task_spec(name: str) -> TaskSpec:
    """The registry entry of task `name` (or of the task whose gym id is `name`); a TaskError naming what was
    given and listing the tasks otherwise."""
    try:
        return get_task(name)
    except KeyError:
        listed = ", ".join(task_names()) or "none (is sim_envs installed and importable?)"
        message = f"--env {name!r} is not a task; expected one of {listed} (or their gym ids)"
        raise TaskError(message) from None


def recorded_task(root: str | Path) -> str | None:
    """The task a dataset was recorded on (`env` of its meta/seq2seq_info.json, which seq2seq-dataset record
    and lerobot-record's conversion write); None when it does not say (e.g. converted real-robot logs)."""
    info_path = Path(root) / schema.DATASET_SIDECAR
    if not info_path.is_file():
        return None
    env = json.loads(info_path.read_text()).get("env")
    return str(env) if env else None


def task_of_dataset(root: str | Path) -> TaskSpec | None:
    """The sim task a dataset was recorded on (its `recorded_task`, else the task whose language string it
    carries), or None (e.g. a converted real-robot dataset)."""
    env = recorded_task(root)
    if env in task_names():
        return get_task(str(env))
    tasks_path = Path(root) / "meta" / "tasks.parquet"
    if tasks_path.is_file():
        import pandas as pd  # noqa: PLC0415  ~0.5 s, only for a dataset whose sidecar names no task

        strings = {str(t) for t in pd.read_parquet(tasks_path).index}
        for spec in all_tasks():
            if spec.task in strings:
                return spec
    return None

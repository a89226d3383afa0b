"""The task registry: every tool reads it, so a third task is a task file and an entry, nothing else.

`toy_task.py` is such a task file; registering its TaskSpec here (the "entry") makes it available to
`seq2seq-dataset record`, `seq2seq-eval` (through its generated LeRobot EnvConfig), `seq2seq-replay` and
`lerobot-eval --env.type=toy_press`, with no other change.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import sim_envs
from sim_envs.tasks import Metric, TaskSpec, get_task, register_task, task_names
from tests.envs import toy_task


@pytest.fixture(scope="module")
def toy() -> TaskSpec:
    return register_task(toy_task.TASK)


def test_builtin_tasks_are_registered() -> None:
    assert {"door_open", "snap_on"} <= set(task_names())
    assert get_task("Seq2Seq/SnapOn-v0").name == "snap_on"  # gym ids resolve too
    with pytest.raises(KeyError, match=re.escape("unknown task 'nope': expected one of door_open, snap_on")):
        get_task("nope")


def test_spec_is_validated() -> None:
    with pytest.raises(ValueError, match=re.escape("exploration='Descend', expected 'module:attribute'")):
        TaskSpec(
            name="bad", env_entry_point="m:E", gym_id="x", lerobot_gym_id="y", task="t",
            hidden_names=("a",), hidden_units=("m",), exploration="Descend", skill="m:s", blind_skill="m:b",
        )  # fmt: skip
    with pytest.raises(ValueError, match="reduce='median'"):
        Metric("k", "label", "m", "median")  # type: ignore[arg-type]


def test_a_taken_name_is_refused(toy: TaskSpec) -> None:
    assert register_task(toy) is toy  # the same spec again: a no-op
    from dataclasses import replace

    with pytest.raises(ValueError, match="already registered"):
        register_task(replace(toy, task="something else"))


def test_toy_task_goes_through_record_eval_and_replay(toy: TaskSpec, tmp_path: Path) -> None:
    from lerobot.envs.configs import EnvConfig

    import lerobot_policy_seq2seq  # noqa: F401  registers the env configs of every task
    from dataset_tools.reader import read_episodes
    from dataset_tools.record import record
    from dataset_tools.validate import validate
    from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate
    from lerobot_seq2seq.viz.trace import trace_from_dataset

    # LeRobot's EnvConfig, generated from the spec (lerobot-eval --env.type=toy_press)
    cfg = EnvConfig.get_choice_class("toy_press")()
    assert cfg.gym_id == toy.lerobot_gym_id and cfg.episode_length == toy.max_episode_steps

    root = record("toy_press", 3, tmp_path / "toy", seed=0, progress=False)
    assert validate(root).problems == []
    eps = read_episodes(root)
    assert len(eps) == 3 and all(e.task == "press the plate" for e in eps)
    assert all(e.n_exploration > 0 and e.n_skill > 0 for e in eps)

    out = evaluate(EvalConfig(policy_path="expert", env="toy_press", episodes=4, n_envs=2, progress=False))
    assert out["summary"]["successes"] == 4
    assert set(out["episodes"][0]["metrics"]) == {"min_centre_offset"}
    assert out["episodes"][0]["metrics"]["min_centre_offset"] < 0.015

    trace = trace_from_dataset(root, 0)
    assert trace.scene is not None and trace.scene.task == "toy_press"
    assert [s.name for s in trace.scene.shapes] == ["plate"]
    assert sim_envs.get_task("toy_press") is toy

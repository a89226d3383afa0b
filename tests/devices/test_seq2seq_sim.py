"""The `seq2seq_sim` robot and the `seq2seq_expert` teleoperator (lerobot_seq2seq/devices), in-process:
features against the schema, stepping, refusals, pairing, and the expert's episode equal to the one
`seq2seq-dataset record` records (run_expert_episode) for the same seed."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.robots import check_control_rate, episode_ended, make_robot_from_config, start_episode
from lerobot.teleoperators import make_teleoperator_from_config
from lerobot.utils.feature_utils import hw_to_dataset_features

import lerobot_policy_seq2seq  # noqa: F401  registers the robot and teleoperator types, as LeRobot does
from dataset_tools import schema
from lerobot_seq2seq.devices import Seq2SeqExpertConfig, Seq2SeqSimConfig
from lerobot_seq2seq.devices.seq2seq_expert import Seq2SeqExpert
from lerobot_seq2seq.devices.seq2seq_sim import (
    END_NAME,
    RAW_ACTION_NAMES,
    RAW_STATE_NAMES,
    Seq2SeqSim,
    conversion_mapping,
)
from sim_envs.base_env import CONTROL_DT, MAX_DPOS
from sim_envs.experts import run_expert_episode
from sim_envs.lerobot_envs import DoorOpenEnvConfig
from sim_envs.tasks import all_tasks, get_task

REPO = Path(__file__).resolve().parents[2]
SEED = 3


@pytest.fixture
def robot() -> Iterator[Seq2SeqSim]:
    r = make_robot_from_config(Seq2SeqSimConfig(env=DoorOpenEnvConfig(), seed=SEED))
    assert isinstance(r, Seq2SeqSim)
    r.connect()
    yield r
    r.disconnect()


def _still(phase: float = schema.PHASE_EXPLORATION) -> dict[str, float]:
    return {**dict.fromkeys(schema.ACTION_NAMES, 0.0), "phase": phase}


def test_features_are_the_schemas_with_the_labels_as_named_components(robot: Seq2SeqSim) -> None:
    assert list(robot.observation_features) == [*schema.STATE_NAMES, *schema.HIDDEN_NAMES]
    assert list(robot.action_features) == [*schema.ACTION_NAMES, "phase", "success"]
    assert all(v is float for v in [*robot.observation_features.values(), *robot.action_features.values()])
    assert robot.robot_type == schema.ROBOT_TYPE and robot.cameras == {}
    obs = robot.get_observation()
    assert list(obs) == list(robot.observation_features)
    hidden = np.array([obs[k] for k in schema.HIDDEN_NAMES])
    np.testing.assert_array_equal(hidden, robot.expert_view().info["hidden_state"])
    # what lerobot-record makes of them: one vector each, in this order (what the mapping indexes)
    feats = {
        **hw_to_dataset_features(robot.observation_features, "observation"),
        **hw_to_dataset_features(robot.action_features, "action"),
    }
    assert feats[schema.OBS_STATE]["names"] == list(RAW_STATE_NAMES)
    assert feats[schema.ACTION]["names"] == list(RAW_ACTION_NAMES)
    teleop_keys = list(Seq2SeqExpert(Seq2SeqExpertConfig()).action_features)
    assert teleop_keys == [*schema.ACTION_NAMES, "phase", END_NAME]


def test_the_control_rate_is_the_tasks(robot: Seq2SeqSim) -> None:
    assert robot.descriptor.fps == round(1 / CONTROL_DT) == 10
    check_control_rate(robot, 10)
    with pytest.raises(ValueError, match=re.escape("pass --dataset.fps=10")):
        check_control_rate(robot, 30, "--dataset.fps")


@pytest.mark.parametrize("spec", all_tasks(), ids=lambda s: s.name)
def test_the_shipped_mappings_are_the_raw_layouts(spec) -> None:
    path = REPO / "configs" / "mappings" / f"seq2seq_sim_{spec.name}.json"
    assert json.loads(path.read_text()) == conversion_mapping(spec)


def test_send_action_moves_the_sim_and_returns_the_clipped_action(robot: Seq2SeqSim) -> None:
    before = robot.get_observation()
    sent = robot.send_action({**_still(), "dx": 1.0, "dz": -0.005})  # dx far beyond the bound
    after = robot.get_observation()
    assert sent["dx"] == pytest.approx(MAX_DPOS) and sent["dz"] == pytest.approx(-0.005)
    assert sent["phase"] == schema.PHASE_EXPLORATION and sent["success"] == 0.0
    assert after["x"] > before["x"] + 1e-3, (before["x"], after["x"])
    assert [after[k] for k in schema.HIDDEN_NAMES] == [before[k] for k in schema.HIDDEN_NAMES]


@pytest.mark.parametrize(
    ("action", "message"),
    [
        ({"dx": 0.0, "dy": 0.0, "phase": 0.0},
         "missing ['dz', 'drx', 'dry', 'drz'], unknown []"),
        ({**_still(), "gripper": 1.0}, "missing [], unknown ['gripper']"),
        ({**_still(), "dx": np.zeros(6)}, "seq2seq_sim action 'dx' = "),
        ({**_still(), "dy": float("nan")}, "seq2seq_sim action 'dy' = nan, expected a finite number"),
        (_still(phase=0.5), "seq2seq_sim action 'phase' = 0.5, expected 0.0 (exploration) or 1.0 (skill)"),
    ],
)  # fmt: skip
def test_a_malformed_action_is_refused_and_nothing_moves(robot: Seq2SeqSim, action, message: str) -> None:
    before = robot.expert_view().state
    with pytest.raises(ValueError, match=re.escape(message)):
        robot.send_action(action)
    np.testing.assert_array_equal(robot.expert_view().state, before)


def test_the_config_refuses_what_it_cannot_run() -> None:
    other = EnvConfig.get_choice_class("aloha")()
    with pytest.raises(ValueError, match=re.escape("--robot.env.type='aloha' is not a task of this plugin")):
        Seq2SeqSimConfig(env=other)
    with pytest.raises(ValueError, match=re.escape("--robot.seed=1000000, expected 0 <= seed < 1000000")):
        Seq2SeqSimConfig(env=DoorOpenEnvConfig(), seed=1_000_000)
    with pytest.raises(ValueError, match=re.escape("--robot.env.fps=30, expected 10: the tasks step")):
        Seq2SeqSimConfig(env=DoorOpenEnvConfig(fps=30))
    with pytest.raises(ValueError, match=re.escape("--teleop.robot_id is empty")):
        Seq2SeqExpertConfig(robot_id="")


def test_the_teleoperator_pairs_by_id_and_ids_are_unique(robot: Seq2SeqSim) -> None:
    lost = make_teleoperator_from_config(Seq2SeqExpertConfig(robot_id="elsewhere"))
    with pytest.raises(LookupError, match=re.escape("no seq2seq_sim robot with id 'elsewhere'")):
        lost.connect()
    with pytest.raises(
        ValueError, match=re.escape("a seq2seq_sim robot with id 'seq2seq_sim' is already alive")
    ):
        Seq2SeqSim(Seq2SeqSimConfig(env=DoorOpenEnvConfig()))
    teleop = make_teleoperator_from_config(Seq2SeqExpertConfig())
    teleop.connect()
    assert isinstance(teleop, Seq2SeqExpert) and teleop.robot is robot
    robot.disconnect()  # leaves the registry: another robot may take the id, and the expert refuses to act
    with pytest.raises(RuntimeError, match=re.escape("its robot 'seq2seq_sim' is not connected")):
        teleop.get_action()
    again = Seq2SeqSim(Seq2SeqSimConfig(env=DoorOpenEnvConfig()))
    again.disconnect()


def test_episodes_are_seeded_in_order(robot: Seq2SeqSim) -> None:
    start_episode(robot)  # lerobot-record's reset before the first episode: still the first episode
    assert robot.episode_seed == SEED
    robot.send_action(_still())
    start_episode(robot)
    assert robot.episode_seed == SEED + 1
    ref, _ = get_task("door_open").make_env().reset(seed=SEED + 1)
    np.testing.assert_array_equal(robot.expert_view().state, ref)


@pytest.mark.parametrize("task", [s.name for s in all_tasks()])
def test_the_expert_plays_the_episode_seq2seq_dataset_record_records(task: str) -> None:
    """Through LeRobot's loop order (observe, teleop, send), the same frames as run_expert_episode: the
    same states, applied actions and phases, the episode ending where it ends, the success recorded."""
    env_cfg = EnvConfig.get_choice_class(task)()
    robot = Seq2SeqSim(Seq2SeqSimConfig(env=env_cfg, seed=SEED, id=f"equal_{task}"))
    teleop = make_teleoperator_from_config(Seq2SeqExpertConfig(robot_id=f"equal_{task}"))
    robot.connect()
    teleop.connect()
    try:
        start_episode(robot)
        states, actions, phases = [], [], []
        sent: dict[str, float] = {}
        while not episode_ended(robot):
            obs = robot.get_observation()
            sent = robot.send_action(teleop.get_action())
            states.append([obs[k] for k in schema.STATE_NAMES])
            actions.append([sent[k] for k in schema.ACTION_NAMES])
            phases.append(sent["phase"])
            assert len(states) <= 200, "the episode does not end"
        ref = run_expert_episode(get_task(task).make_env(), SEED)
        assert sent["success"] == float(ref.success)
        np.testing.assert_array_equal(np.array(states, dtype=np.float32), ref.states)
        np.testing.assert_array_equal(np.array(actions, dtype=np.float32), ref.actions)
        np.testing.assert_array_equal(np.array(phases, dtype=np.float32), ref.phases)
        assert 0 < ref.phases.sum() < len(ref)  # both phases, exploration first (the equality above)
        # after the end: nothing applied, and the expert asks for nothing
        frozen = robot.expert_view().state
        asked = teleop.get_action()
        assert asked[END_NAME] == 1.0 and [asked[k] for k in schema.ACTION_NAMES] == [0.0] * 6
        late = robot.send_action({**_still(schema.PHASE_SKILL), "dx": 0.01})
        assert [late[k] for k in schema.ACTION_NAMES] == [0.0] * 6
        np.testing.assert_array_equal(robot.expert_view().state, frozen)
    finally:
        teleop.disconnect()
        robot.disconnect()

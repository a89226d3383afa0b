"""FrankaSeq2Seq through its Backend interface with a kinematic fake arm (fakes.FakeArm): the LeRobot
contract, the 18-D observation, the action, every limit tripping at the robot level (the arm is left
stopped and refuses to move until recover()), dry run, reflexes with and without auto_recover."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from lerobot.robots.utils import make_robot_from_config
from lerobot.utils.feature_utils import hw_to_dataset_features

from dataset_tools import schema
from lerobot_robot_franka_seq2seq import (
    FrankaSeq2Seq,
    FrankaSeq2SeqConfig,
    NetFTConfig,
    RobotStoppedError,
    SafetyConfig,
    SafetyLimitError,
    WrenchConfig,
)
from lerobot_robot_franka_seq2seq.backend import FrankyBackend
from lerobot_robot_franka_seq2seq.franka_seq2seq import ACTION_KEYS, OBS_KEYS, schema_name
from tests.franka.fakes import HOME_POSITION, FakeArm

ZERO = dict.fromkeys(ACTION_KEYS, 0.0)


def _robot(**kw) -> tuple[FrankaSeq2Seq, FakeArm]:
    arm = FakeArm()
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(**kw), backend=arm)
    robot.connect()
    return robot, arm


def _act(**components: float) -> dict[str, float]:
    """An action dict from schema names: _act(dx=0.01) -> {"dx.pos": 0.01, ...}."""
    return {**ZERO, **{f"{k}.pos": v for k, v in components.items()}}


def test_registered_and_made_by_lerobot():
    robot = make_robot_from_config(FrankaSeq2SeqConfig())
    assert isinstance(robot, FrankaSeq2Seq) and not robot.is_connected


def test_features_are_the_datasets():
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=FakeArm())
    obs = hw_to_dataset_features(robot.observation_features, "observation")
    act = hw_to_dataset_features(robot.action_features, "action")
    want = schema.features(with_hidden_state=False)
    assert obs[schema.OBS_STATE]["shape"] == want[schema.OBS_STATE]["shape"] == (18,)
    assert act[schema.ACTION]["shape"] == want[schema.ACTION]["shape"] == (6,)
    # the schema's names, in its order, with the suffix lerobot-rollout needs (.vel for the twist only)
    assert [schema_name(k) for k in obs[schema.OBS_STATE]["names"]] == want[schema.OBS_STATE]["names"]
    assert [schema_name(k) for k in act[schema.ACTION]["names"]] == want[schema.ACTION]["names"]
    assert [k for k in OBS_KEYS if k.endswith(".vel")] == [f"{n}.vel" for n in schema.STATE_NAMES[12:]]
    assert all(k.endswith((".pos", ".vel")) for k in (*OBS_KEYS, *ACTION_KEYS))


def test_observation_at_connect_and_action_moves_the_target():
    robot, arm = _robot()
    try:
        obs = robot.get_observation()
        assert list(obs) == list(OBS_KEYS)
        assert [schema_name(k) for k in obs] == list(schema.STATE_NAMES)
        state = np.array(list(obs.values()))
        np.testing.assert_allclose(state[schema.POSE_SLICE], [*HOME_POSITION, 0, 0, 0], atol=1e-6)
        sent = robot.send_action(_act(dx=0.01, drz=0.03))
        assert sent == _act(dx=0.01, drz=0.03)
        robot.send_action(_act(dx=0.01, drz=0.03))
        state = np.array(list(robot.get_observation().values()))
        # target_{t+1} = target_t + a_t in the dataset's coordinates, rotation about the reference's z
        np.testing.assert_allclose(
            state[schema.POSE_SLICE], [*(HOME_POSITION + np.array([0.02, 0, 0])), 0, 0, 0.06], atol=1e-6
        )
    finally:
        robot.disconnect()
    assert not arm.connected and not arm.tracking


def test_missing_action_key_names_the_keys():
    robot, _ = _robot()
    try:
        with pytest.raises(ValueError, match=re.escape("action lacks ['drz.pos']")):
            robot.send_action({k: 0.0 for k in ACTION_KEYS[:5]})
    finally:
        robot.disconnect()


def test_not_connected_is_refused():
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=FakeArm())
    with pytest.raises(ConnectionError, match="not connected"):
        robot.get_observation()


def _assert_stopped_and_recovers(robot: FrankaSeq2Seq, arm: FakeArm) -> None:
    assert not arm.tracking and robot.stopped_reason is not None
    with pytest.raises(RobotStoppedError, match="call recover"):
        robot.send_action(ZERO)
    robot.recover()
    assert arm.tracking and robot.stopped_reason is None
    robot.send_action(_act(dx=0.001))


@pytest.mark.parametrize(
    ("action", "limit"),
    [
        (_act(dz=0.03), "max_action_step"),
        (_act(dry=-0.06), "max_action_step"),
    ],
)
def test_action_step_trips_and_stops(action, limit):
    robot, arm = _robot()
    try:
        n = len(arm.targets)
        with pytest.raises(SafetyLimitError, match=limit):
            robot.send_action(action)
        assert len(arm.targets) == n  # nothing was sent
        _assert_stopped_and_recovers(robot, arm)
    finally:
        robot.disconnect()


def test_workspace_trips_and_stops():
    robot, arm = _robot(safety=SafetyConfig(workspace_high=(0.565, 0.45, 0.7)))
    try:
        robot.send_action(_act(dx=0.01))
        with pytest.raises(SafetyLimitError, match=re.escape("target x is 0.57 m, the limit is 0.565 m")):
            robot.send_action(_act(dx=0.01))
        np.testing.assert_allclose(
            arm.position, HOME_POSITION + np.array([0.01, 0, 0])
        )  # the last safe target
        _assert_stopped_and_recovers(robot, arm)
    finally:
        robot.disconnect()


def test_cone_trips_and_stops():
    robot, arm = _robot(safety=SafetyConfig(cone_half_angle=0.08))
    try:
        robot.send_action(_act(drx=0.05))
        with pytest.raises(SafetyLimitError, match="cone_half_angle"):
            robot.send_action(_act(drx=0.05))
        _assert_stopped_and_recovers(robot, arm)
    finally:
        robot.disconnect()


@pytest.mark.parametrize(
    ("field", "index", "value", "limit"),
    [
        ("franka_wrench", 2, -45.0, "max_force"),
        ("franka_wrench", 3, 7.0, "max_torque"),
        ("twist", 0, 0.3, "max_linear_speed"),
        ("twist", 4, -1.2, "max_angular_speed"),
    ],
)
def test_measured_limits_trip_and_stop(field, index, value, limit):
    robot, arm = _robot()
    try:
        getattr(arm, field)[index] = value
        with pytest.raises(SafetyLimitError, match=re.escape(f"safety limit {limit}")):
            robot.get_observation()
        getattr(arm, field)[index] = 0.0
        _assert_stopped_and_recovers(robot, arm)
    finally:
        robot.disconnect()


def test_wrench_is_tared_at_episode_start():
    arm = FakeArm()
    arm.franka_wrench[:] = [1.0, 2.0, -5.0, 0.1, 0.0, 0.0]  # the tool's weight in the estimate
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=arm)
    robot.connect()
    try:
        np.testing.assert_allclose(list(robot.get_observation().values())[:6], 0.0, atol=1e-6)
        arm.franka_wrench[2] -= 4.0
        assert robot.get_observation()["fz.pos"] == pytest.approx(-4.0)
    finally:
        robot.disconnect()


def test_reflex_stops_without_auto_recover():
    robot, arm = _robot()
    try:
        arm.end_motion = "libfranka: cartesian_reflex"
        with pytest.raises(
            RobotStoppedError, match=re.escape("the robot stopped the motion: libfranka: cartesian_reflex")
        ):
            robot.get_observation()
        assert arm.recoveries == 0
        _assert_stopped_and_recovers(robot, arm)
    finally:
        robot.disconnect()


def test_reflex_recovered_only_when_asked():
    robot, arm = _robot(auto_recover=True)
    try:
        arm.end_motion = "libfranka: cartesian_reflex"
        arm.errors = True
        robot.get_observation()
        assert arm.recoveries == 1 and arm.tracking
    finally:
        robot.disconnect()


def test_errors_at_connect_need_auto_recover():
    arm = FakeArm()
    arm.errors = True
    with pytest.raises(RobotStoppedError, match="auto_recover=true"):
        FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=arm).connect()
    assert arm.recoveries == 0
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(auto_recover=True), backend=arm)
    robot.connect()
    assert arm.recoveries == 1
    robot.disconnect()


def test_dry_run_never_moves():
    robot, arm = _robot(dry_run=True)
    try:
        assert not arm.tracking
        for _ in range(3):
            robot.send_action(_act(dy=0.01))
        assert arm.targets == [] and not arm.tracking
        np.testing.assert_allclose(robot.dry_run_targets[-1][:3], HOME_POSITION + np.array([0, 0.03, 0]))
        with pytest.raises(SafetyLimitError, match="max_action_step"):  # still checked
            robot.send_action(_act(dy=0.5))
    finally:
        robot.disconnect()


def test_netft_source_selected_by_config(netft_server):
    cfg = FrankaSeq2SeqConfig(
        wrench=WrenchConfig(
            source="ati_netft", netft=NetFTConfig(host="127.0.0.1", port=netft_server.port, bias_samples=2)
        )
    )
    arm = FakeArm()
    robot = FrankaSeq2Seq(cfg, backend=arm)
    netft_server.wrench[:] = [0, 0, 10.0, 0, 0, 0]  # bias
    robot.connect()
    try:
        netft_server.wrench[2] = 60.0  # +50 N along sensor z = EE z = base -z (EE pointing down)
        with pytest.raises(SafetyLimitError, match=re.escape("|force| is 50 N, the limit is 40 N")):
            robot.get_observation()
        assert not arm.tracking
    finally:
        robot.disconnect()


def test_without_franky_connect_names_the_extra_to_install(monkeypatch):
    """franky-control is the optional `franka` extra: connecting without it says what to install, and
    everything else (configs, safety, fakes) works without it."""
    monkeypatch.setitem(sys.modules, "franky", None)  # what `import franky` meets when it is not installed
    backend = FrankyBackend(FrankaSeq2SeqConfig(robot_ip="127.0.0.1"))
    with pytest.raises(ImportError, match=re.escape("pip install -e '.[franka]'")):
        backend.connect()

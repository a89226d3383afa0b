"""Every safety limit, tripped by a pure check (the robot-level trips are in test_robot.py and
test_franky_sim.py), and the configs' validation."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from dataset_tools import schema
from lerobot_robot_franka_seq2seq import FrankaSeq2SeqConfig, NetFTConfig, SafetyConfig, WrenchConfig
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import DEFAULT_MAX_ACTION_STEP
from lerobot_robot_franka_seq2seq.geometry import (
    pose_coordinates,
    pose_from_coordinates,
    quat_to_mat,
    tool_axis_angle,
    wrench_to_base,
)
from lerobot_robot_franka_seq2seq.safety import (
    SafetyLimitError,
    check_action,
    check_measured,
    check_target,
)
from sim_envs.base_env import ACTION_HIGH

CFG = SafetyConfig()
INSIDE = np.array([0.5, 0.0, 0.3, 0.0, 0.0, 0.0])


def test_default_action_step_is_the_simulators():
    np.testing.assert_allclose(DEFAULT_MAX_ACTION_STEP, ACTION_HIGH, rtol=1e-6)


def test_within_limits_passes():
    check_action(np.array([0.02, -0.02, 0.0, 0.05, 0.0, -0.05]), CFG)
    check_target(INSIDE, CFG)
    check_measured(np.zeros(schema.STATE_DIM), CFG)


@pytest.mark.parametrize("i", range(6))
def test_action_step_trips_on_each_component(i):
    a = np.zeros(6)
    a[i] = -1.01 * CFG.max_action_step[i]
    with pytest.raises(SafetyLimitError, match=re.escape(f"action component {schema.ACTION_NAMES[i]}")) as e:
        check_action(a, CFG)
    assert e.value.limit == "max_action_step"
    assert f"+-{CFG.max_action_step[i]:.4g}" in str(e.value)


def test_action_not_finite_trips():
    with pytest.raises(SafetyLimitError, match="6 finite values"):
        check_action(np.array([0.0, np.nan, 0, 0, 0, 0]), CFG)


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("side", ["low", "high"])
def test_workspace_box_trips(axis, side):
    t = INSIDE.copy()
    bound = (CFG.workspace_low if side == "low" else CFG.workspace_high)[axis]
    t[axis] = bound + (-1e-3 if side == "low" else 1e-3)
    with pytest.raises(SafetyLimitError, match=re.escape(f"target {'xyz'[axis]} is {t[axis]:.4g} m")) as e:
        check_target(t, CFG)
    assert e.value.limit == f"workspace_{side}"
    assert f"the limit is {bound:.4g} m" in str(e.value)


def test_orientation_cone_trips_on_tilt_not_on_spin():
    spin = INSIDE.copy()
    spin[5] = 2.0  # 2 rad about the tool axis: no tilt
    check_target(spin, CFG)
    tilt = INSIDE.copy()
    tilt[3] = CFG.cone_half_angle + 0.01
    with pytest.raises(SafetyLimitError, match=re.escape(f"the limit is {CFG.cone_half_angle:.4g} rad")) as e:
        check_target(tilt, CFG)
    assert e.value.limit == "cone_half_angle"


@pytest.mark.parametrize(
    ("index", "limit", "bound"),
    [
        (0, "max_force", CFG.max_force),
        (5, "max_torque", CFG.max_torque),
        (13, "max_linear_speed", CFG.max_linear_speed),
        (17, "max_angular_speed", CFG.max_angular_speed),
    ],
)
def test_measured_limits_trip(index, limit, bound):
    s = np.zeros(schema.STATE_DIM)
    s[index] = -1.05 * bound  # the norm, whatever the sign
    with pytest.raises(SafetyLimitError, match=re.escape(f"safety limit {limit}")) as e:
        check_measured(s, CFG)
    assert e.value.limit == limit
    assert f"{bound:.4g}" in str(e.value) and f"{1.05 * bound:.4g}" in str(e.value)
    assert "robot was stopped" in str(e.value)


def test_force_norm_not_per_axis():
    s = np.zeros(schema.STATE_DIM)
    s[:3] = 0.6 * CFG.max_force  # each axis below, the norm (1.04 x) above
    with pytest.raises(SafetyLimitError, match="max_force"):
        check_measured(s, CFG)


def test_configs_report_every_problem_at_once():
    with pytest.raises(ValueError) as e:
        SafetyConfig(max_force=-1.0, cone_half_angle=4.0, workspace_low=(1.0, 0.0, 0.0))
    msg = str(e.value)
    assert "max_force is -1.0" in msg and "cone_half_angle is 4.0" in msg and "workspace_low" in msg
    with pytest.raises(ValueError) as e:
        FrankaSeq2SeqConfig(fps=0, realtime="soft", reference_quaternion=(1.0, 1.0, 0.0, 0.0))
    msg = str(e.value)
    assert "fps is 0" in msg and "realtime is 'soft'" in msg and "reference_quaternion" in msg
    with pytest.raises(ValueError, match=re.escape("source is 'jr3'")):
        WrenchConfig(source="jr3")
    with pytest.raises(ValueError) as e:
        NetFTConfig(port=0, counts_per_force=0.0, sensor_quaternion_in_ee=(0.0, 0.0, 0.0, 0.0))
    msg = str(e.value)
    assert "port is 0" in msg and "counts_per_force is 0.0" in msg and "sensor_quaternion_in_ee" in msg


def test_pose_coordinates_round_trip_and_add_up():
    q_ref = np.array([0.0, 1.0, 0.0, 0.0])
    coords = np.array([0.5, 0.1, 0.2, 0.1, -0.2, 0.3])
    p, q = pose_from_coordinates(coords, q_ref)
    np.testing.assert_allclose(pose_coordinates(p, q, q_ref), coords, atol=1e-12)
    assert tool_axis_angle(np.zeros(6)) == 0.0
    assert math.isclose(tool_axis_angle(np.array([0, 0, 0, 0.3, 0, 0])), 0.3, rel_tol=1e-9)


def test_wrench_transform_rotation_and_lever_arm():
    # Sensor rotated 90 deg about the EE z axis, 0.1 m along EE z; EE pointing down (180 deg about x).
    q_se = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    p_se = np.array([0.0, 0.0, 0.1])
    q_oe = np.array([0.0, 1.0, 0.0, 0.0])
    w = wrench_to_base(np.array([1.0, 0, 0, 0, 0, 0]), q_se, p_se, q_oe)
    f_E = np.array([0.0, 1.0, 0.0])  # sensor x = EE y
    tau_E = np.cross(p_se, f_E)  # (-0.1, 0, 0)
    np.testing.assert_allclose(w[:3], quat_to_mat(q_oe) @ f_E, atol=1e-12)
    np.testing.assert_allclose(w[3:], quat_to_mat(q_oe) @ tau_E, atol=1e-12)
    np.testing.assert_allclose(w, [0, -1, 0, -0.1, 0, 0], atol=1e-12)

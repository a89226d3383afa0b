"""Door-open env: API, determinism, reset distribution, physics sanity, state save/restore, robustness."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_envs
from sim_envs.base_env import ACTION_HIGH, MAX_DPOS, MAX_DROT, N_SUBSTEPS, PHYSICS_DT
from sim_envs.robot import PROBE_RADIUS, ImpedanceGains
from sim_envs.tasks.door_open import (
    DOOR_FRONT_X,
    GAP_XY,
    HIDDEN_HIGH,
    HIDDEN_LOW,
    HINGE_XY,
    DoorOpenEnv,
    cabin_to_world,
)


def test_rates_and_bounds() -> None:
    assert PHYSICS_DT <= 0.002 and pytest.approx(0.1) == PHYSICS_DT * N_SUBSTEPS
    assert MAX_DPOS == 0.02 and MAX_DROT == 0.05
    np.testing.assert_array_equal(ACTION_HIGH, np.array([0.02] * 3 + [0.05] * 3, dtype=np.float32))


@pytest.mark.slow
def test_check_env_passes() -> None:
    env = gym.make(sim_envs.DOOR_OPEN_ID, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 1
    env.close()


def test_lerobot_obs_type_is_dict() -> None:
    env = gym.make(sim_envs.DOOR_OPEN_LEROBOT_ID)
    obs, _ = env.reset(seed=0)
    assert (
        set(obs) == {"agent_pos"} and obs["agent_pos"].shape == (18,) and obs["agent_pos"].dtype == np.float32
    )
    assert env.spec is not None and env.spec.max_episode_steps == 100
    env.close()


@pytest.mark.slow
def test_pixels_agent_pos_adds_the_frame_and_keeps_the_episode() -> None:
    """The observation LeRobot 0.7's lerobot-eval gets (its videos come from `pixels`): the rendered frame
    beside the same state, step for step, as the state-only twin."""
    spec = sim_envs.get_task("door_open")
    seen = spec.make_env("pixels_agent_pos", render_mode="rgb_array", render_width=40, render_height=30)
    blind = spec.make_env("lerobot")
    assert seen.observation_space["pixels"].shape == (30, 40, 3)
    (obs, _), (ref, _) = seen.reset(seed=5), blind.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(3):
        assert set(obs) == {"agent_pos", "pixels"} and seen.observation_space.contains(obs)
        assert obs["pixels"].std() > 1  # a rendered scene, not a blank frame
        np.testing.assert_array_equal(obs["agent_pos"], ref["agent_pos"])
        action = rng.uniform(-1, 1, 6) * ACTION_HIGH
        obs, ref = seen.step(action)[0], blind.step(action)[0]
    seen.close()
    blind.close()


def _rollout(env: DoorOpenEnv, seed: int, n: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, *_ = env.step(rng.uniform(-1, 1, 6) * ACTION_HIGH)
        out.append(obs)
    return np.array(out)


def test_same_seed_same_trajectory(env: DoorOpenEnv) -> None:
    a, b = _rollout(env, 3, 12), _rollout(env, 3, 12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(env, 4, 12))


def test_hidden_state_in_range_and_varies(env: DoorOpenEnv) -> None:
    hidden = np.array([env.reset(seed=s)[1]["hidden_state"] for s in range(40)])
    assert hidden.dtype == np.float32 and hidden.shape == (40, 3)
    assert np.all(hidden >= HIDDEN_LOW) and np.all(hidden <= HIDDEN_HIGH)
    assert np.all(hidden.std(axis=0) > 0.2 * (HIDDEN_HIGH - HIDDEN_LOW) / np.sqrt(12))
    assert len({tuple(h) for h in hidden}) == 40


def test_hidden_state_not_in_observation(env: DoorOpenEnv) -> None:
    obs0, _ = env.reset(seed=0)
    obs1, _ = env.reset(seed=1)
    np.testing.assert_allclose(obs0, obs1, atol=1e-6)  # same robot start whatever the cabin pose


def test_reset_at_rest_target_is_ee_pose(env: DoorOpenEnv) -> None:
    obs, info = env.reset(seed=5)
    np.testing.assert_allclose(info["target_pose"], obs[6:12], atol=1e-6)
    np.testing.assert_allclose(obs[9:12], 0.0, atol=1e-6)
    for _ in range(5):
        obs, *_ = env.step(np.zeros(6))
    np.testing.assert_allclose(obs[6:9], info["target_pose"][:3], atol=5e-4)
    assert np.abs(obs[:6]).max() < 0.05 and np.abs(obs[12:]).max() < 0.01


def test_geometry_constants_match_model(env: DoorOpenEnv) -> None:
    m = env.model
    env.reset(seed=0)
    door = m.body("door")
    np.testing.assert_allclose(door.pos[:2], HINGE_XY)
    gap = m.site("handle_gap").pos[:2] + door.pos[:2]
    np.testing.assert_allclose(gap, GAP_XY, atol=1e-9)
    panel = m.geom("door_panel")
    assert door.pos[0] + panel.pos[0] - panel.size[0] == pytest.approx(DOOR_FRONT_X)
    hidden = env.hidden_state
    np.testing.assert_allclose(
        env.data.site_xpos[m.site("handle_gap").id][:2], cabin_to_world(hidden, GAP_XY), atol=1e-6
    )


def test_press_force_matches_stiffness(env: DoorOpenEnv) -> None:
    """Press the probe tip on the flat carcass top with a 15 mm target offset: f_z ~= K * 15 mm."""
    obs, info = env.reset(seed=0)
    top = cabin_to_world(info["hidden_state"], np.array([0.17, 0.0]))  # carcass centre, top at z = 0.27
    contact_z = 0.27 + PROBE_RADIUS
    offset = 0.015
    for goal in (np.array([top[0], top[1], 0.33]), np.array([top[0], top[1], contact_z - offset])):
        for _ in range(25):  # over the door at z 0.33, then straight down
            delta = np.clip(goal - env.target_pose[:3], -MAX_DPOS, MAX_DPOS)
            obs, *_ = env.step(np.r_[delta, 0, 0, 0])
    for _ in range(10):
        obs, *_ = env.step(np.zeros(6))
    k = env.gains.stiffness_pos
    assert obs[8] == pytest.approx(contact_z, abs=2e-3)
    assert obs[2] == pytest.approx(k * offset, rel=0.12), obs[:3]  # external force on the tool points up
    assert np.hypot(obs[0], obs[1]) < 0.15 * obs[2]  # lateral: static friction of the settling
    assert float(np.linalg.norm(obs[:3])) == pytest.approx(env._info()["contact_force"])


def test_free_motion_wrench_is_compensated(env: DoorOpenEnv) -> None:
    env.reset(seed=0)
    for _ in range(6):
        obs, *_ = env.step(np.array([0.0, 0.02, -0.02, 0.0, 0.05, 0.0]))
        assert np.abs(obs[:3]).max() < 1.0 and np.abs(obs[3:6]).max() < 0.3, obs[:6]


def test_target_additivity(env: DoorOpenEnv) -> None:
    _obs, info = env.reset(seed=2)
    start = info["target_pose"].astype(np.float64)
    rng = np.random.default_rng(0)
    actions = (rng.uniform(-1, 1, (20, 6)) * ACTION_HIGH).astype(np.float32)
    for a in actions:
        _, _, _, _, info = env.step(a)
        np.testing.assert_array_equal(info["applied_action"], a)
    np.testing.assert_allclose(env.target_pose, start + actions.astype(np.float64).sum(0), atol=1e-12)
    np.testing.assert_allclose(info["target_pose"], start + actions.sum(0), atol=1e-6)


def test_actions_are_clipped(env: DoorOpenEnv) -> None:
    _, info = env.reset(seed=2)
    start = env.target_pose
    _, _, _, _, info = env.step(np.array([1.0, -1.0, 0.0, 1.0, -1.0, 0.01]))
    np.testing.assert_allclose(info["applied_action"], [0.02, -0.02, 0.0, 0.05, -0.05, 0.01], atol=1e-7)
    np.testing.assert_allclose(env.target_pose - start, info["applied_action"], atol=1e-7)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(5), "action has shape (5,), expected (6,)"),
        (np.zeros((2, 6)), "action has shape (2, 6), expected (6,)"),
        (
            np.array([0, 0, np.nan, 0, 0, 0]),
            "action has non-finite entries at indices [2], expected finite values",
        ),
        (np.array([np.inf, 0, 0, 0, 0, 0]), "action has non-finite entries at indices [0]"),
        ("abc", "action must be array-like of 6 floats"),
    ],
)
def test_bad_actions_raise(env: DoorOpenEnv, action: object, message: str) -> None:
    env.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape(message)):
        env.step(action)  # type: ignore[arg-type]


def test_state_restore_reproduces_continuation(env: DoorOpenEnv) -> None:
    env.reset(seed=7)
    rng = np.random.default_rng(1)
    for _ in range(20):  # get into contact first: push towards the door
        env.step(np.r_[0.02, rng.uniform(-0.01, 0.01), -0.005, 0, 0, 0])
    state = env.get_state()
    actions = rng.uniform(-1, 1, (15, 6)) * ACTION_HIGH
    first = [env.step(a) for a in actions]
    env.reset(seed=99)  # a different cabin pose in between
    env.set_state(state)
    second = [env.step(a) for a in actions]
    for (o1, r1, t1, tr1, i1), (o2, r2, t2, tr2, i2) in zip(first, second, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, tr1) == (r2, t2, tr2)
        assert i1["hinge_angle"] == i2["hinge_angle"]
        np.testing.assert_array_equal(i1["hidden_state"], i2["hidden_state"])


def test_set_state_rejects_foreign_state(env: DoorOpenEnv) -> None:
    env.reset(seed=0)
    state = env.get_state()
    bad = type(state)(**{**vars(state), "physics": state.physics[:-1]})
    with pytest.raises(ValueError, match=re.escape(f"state.physics has shape ({state.physics.size - 1},)")):
        env.set_state(bad)


def test_random_bound_actions_no_warning(env: DoorOpenEnv) -> None:
    """Random actions at the bounds; the full 10,000-step run is in bench/bench_env.py --robustness."""
    rng = np.random.default_rng(0)
    steps = 0
    while steps < 600:
        env.reset(seed=int(rng.integers(1 << 30)))
        for _ in range(100):
            a = rng.choice([-1.0, 1.0], size=6) * ACTION_HIGH
            obs, _, term, trunc, info = env.step(a)
            steps += 1
            assert np.all(np.isfinite(obs)) and not info["sim_unstable"]
            assert np.all(env.data.warning.number == 0), env.data.warning.number
            if term or trunc:
                break


def test_blow_up_is_flagged_not_raised(
    env: DoorOpenEnv, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warning to ./MUJOCO_LOG.TXT
    env.reset(seed=0)
    env.data.qvel[env.controller.dsl] = 1e4  # an exploding state
    obs, _, terminated, truncated, info = env.step(np.zeros(6))
    assert info["sim_unstable"] and terminated and not truncated
    assert np.all(np.isfinite(obs))


def test_episode_is_truncated_at_limit() -> None:
    env = DoorOpenEnv(max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(6))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_bad_config_raises() -> None:
    expected = "obs_type='pixels', expected one of ('state', 'lerobot', 'pixels_agent_pos')"
    with pytest.raises(ValueError, match=re.escape(expected)):
        DoorOpenEnv(obs_type="pixels")
    with pytest.raises(ValueError, match=re.escape("it needs render_mode='rgb_array', got render_mode=None")):
        DoorOpenEnv(obs_type="pixels_agent_pos")
    with pytest.raises(ValueError, match="impedance gains must be finite and >= 0"):
        ImpedanceGains(stiffness_pos=-1.0)


def test_mujoco_model_has_wrist_sensors(env: DoorOpenEnv) -> None:
    m = env.model
    kinds = {m.sensor(i).name: int(m.sensor_type[i]) for i in range(m.nsensor)}
    assert kinds["panda/wrist_force"] == int(mujoco.mjtSensor.mjSENS_FORCE)
    assert kinds["panda/wrist_torque"] == int(mujoco.mjtSensor.mjSENS_TORQUE)
    assert m.nu == 7 and np.all(m.actuator_gainprm[:, 0] == 1.0) and np.all(m.actuator_biastype == 0)
    assert m.opt.timestep == PHYSICS_DT

"""Sensor and dynamics randomization: each factor does what it says and nothing else, seeded, restorable,
and off is bit-identical to an env built without it."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sim_envs.base_env import HOME_QPOS
from sim_envs.randomization import FACTORS, REALISTIC, Randomization, parse
from sim_envs.tasks import get_task

SEED = 1_000_003


def touching_actions(task: str) -> np.ndarray:
    """The task's exploration (it presses on the object: the wrench is far from zero), then 10 holds."""
    env = get_task(task).make_env()
    obs, info = env.reset(seed=SEED)
    ex = get_task(task).make_exploration()
    ex.reset(obs, info, np.random.default_rng(0))
    env.close()
    return np.concatenate([ex.plan, np.zeros((10, 6), dtype=np.float32)])


ACTIONS = {task: touching_actions(task) for task in ("door_open", "snap_on")}


def rollout(task: str, randomization: str | None, seed: int = SEED) -> tuple[np.ndarray, list[dict]]:
    env = get_task(task).make_env(**({} if randomization is None else {"randomization": randomization}))
    obs, info = env.reset(seed=seed)
    out, infos = [obs], [info]
    for a in ACTIONS[task]:
        obs, _, term, trunc, info = env.step(a)
        out.append(obs)
        infos.append(info)
        if term or trunc:
            break
    env.close()
    return np.array(out), infos


@pytest.mark.parametrize("task", ["door_open", "snap_on"])
def test_off_is_bit_identical(task: str) -> None:
    base, base_info = rollout(task, None)
    off, off_info = rollout(task, "off")
    np.testing.assert_array_equal(base, off)
    assert [i["contact_force"] for i in base_info] == [i["contact_force"] for i in off_info]


def test_parse_levels_and_errors() -> None:
    assert parse(None).off and parse("off").off and parse("").off
    real = parse("realistic")
    assert real.name == "realistic" and not real.off
    for factor in FACTORS:  # every factor is on at its realistic value in "realistic"
        one = parse(factor)
        for key, value in REALISTIC[factor].items():
            assert getattr(one, key) == value == getattr(real, key)
    assert parse("bias,latency").latency_steps == 1 and parse("bias,latency").bias_force == 1.5
    with pytest.raises(ValueError, match=re.escape("unknown factor(s) ['wind']")):
        parse("bias,wind")
    with pytest.raises(ValueError, match="expected values >= 0"):
        Randomization(noise_force=-1.0)


@pytest.mark.parametrize("task", ["door_open", "snap_on"])
def test_sensor_factors_change_only_the_wrench_as_specified(task: str) -> None:
    clean, clean_info = rollout(task, "off")
    assert (np.linalg.norm(clean[:, :3], axis=1) > 5.0).sum() > 5  # the exploration presses on the object
    n = len(clean)
    t = np.arange(n) * 0.1  # s, control steps

    bias, bias_info = rollout(task, "bias")
    d = bias[:, :6] - clean[:, :6]
    np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), atol=1e-4)  # a constant per episode
    assert np.abs(d[0, :3]).max() > 0.05 and np.abs(d[0, :3]).max() < 6 * 1.5
    np.testing.assert_array_equal(bias[:, 6:], clean[:, 6:])  # pose and velocity untouched
    assert [i["contact_force"] for i in bias_info] == [
        i["contact_force"] for i in clean_info
    ]  # info is clean

    drift, _ = rollout(task, "drift")
    d = drift[:, :6] - clean[:, :6]
    rate = (d[-1] - d[0]) / t[-1]
    np.testing.assert_allclose(d, d[0] + np.outer(t, rate), atol=1e-4)  # linear in time
    assert np.abs(d[0]).max() < 1e-4 and np.abs(rate[:3]).max() > 1e-3

    noisy, _ = rollout(task, "noise")
    d = noisy[:, :3] - clean[:, :3]
    assert 0.15 < d.std() < 0.45 and abs(d.mean()) < 0.15  # 0.3 N white noise
    np.testing.assert_array_equal(noisy[:, 6:], clean[:, 6:])

    filt, _ = rollout(task, "filter")
    alpha = 1 - np.exp(-0.1 / 0.05)
    y = clean[0, :6].astype(np.float64)
    for k in range(1, n):  # y_k = y_{k-1} + alpha (x_k - y_{k-1})
        y = y + alpha * (clean[k, :6] - y)
        np.testing.assert_allclose(filt[k, :6], y, atol=2e-4)

    late, _ = rollout(task, "latency")
    np.testing.assert_array_equal(late[1:], clean[:-1])  # exactly one control step old
    np.testing.assert_array_equal(late[0], clean[0])


def test_dynamics_factors_change_the_model_per_episode() -> None:
    spec = get_task("door_open")
    env = spec.make_env(randomization="friction,joints,gains").unwrapped
    nominal = spec.make_env().unwrapped
    m, m0 = env.model, nominal.model
    hinge = m.joint("door_hinge").dofadr[0]
    seen = set()
    for seed in range(5):
        env.reset(seed=seed)
        s = env._perturber.draw.scales
        solid = m.geom_contype > 0
        np.testing.assert_allclose(m.geom_friction[solid, 0], m0.geom_friction[solid, 0] * s["friction"])
        assert m.dof_damping[hinge] == pytest.approx(m0.dof_damping[hinge] * s["joints"])
        np.testing.assert_allclose(env.controller.kp, nominal.controller.kp * s["gains"])
        assert 0.5 <= s["friction"] <= 1.5 and 0.5 <= s["joints"] <= 2.0 and 0.8 <= s["gains"] <= 1.2
        seen.add(round(s["friction"], 6))
    assert len(seen) == 5  # drawn anew every episode
    # the snap-on latch is a preloaded spring: its own range, and the reset still starts at rest
    snap = get_task("snap_on").make_env(randomization="joints").unwrapped
    obs, _ = snap.reset(seed=2)
    j = snap.model.joint("panda/latch").id
    scale = snap.model.jnt_stiffness[j] / 3000.0
    assert scale == pytest.approx(snap._perturber.draw.scales["springs"]) and 0.7 <= scale <= 1.3
    assert np.abs(obs[:3]).max() < 1e-3


def test_start_jitter_moves_the_start_pose() -> None:
    env = get_task("door_open").make_env(randomization="start").unwrapped
    obs, info = env.reset(seed=4)
    q = env.data.qpos[env.controller.qsl]
    assert 0 < np.abs(q - HOME_QPOS).max() <= 0.01 + 1e-9
    home = get_task("door_open").make_env().reset(seed=4)[0]
    offset = np.linalg.norm(obs[6:9] - home[6:9])
    assert 1e-4 < offset < 0.02
    np.testing.assert_array_equal(info["target_pose"], obs[6:12])  # the target starts at the jittered pose


def test_same_seed_same_perturbation_and_same_hidden_state() -> None:
    a, ai = rollout("snap_on", "realistic")
    b, _ = rollout("snap_on", "realistic")
    np.testing.assert_array_equal(a, b)
    off_info = rollout("snap_on", "off")[1]
    np.testing.assert_array_equal(ai[0]["hidden_state"], off_info[0]["hidden_state"])
    c, _ = rollout("snap_on", "realistic", seed=SEED + 1)
    assert not np.array_equal(a[:, :6], c[:, :6])


@pytest.mark.parametrize("task", ["door_open", "snap_on"])
def test_state_restore_continues_exactly_under_randomization(task: str) -> None:
    env = get_task(task).make_env(randomization="realistic").unwrapped
    env.reset(seed=SEED)
    for a in ACTIONS[task][:10]:
        env.step(a)
    state = env.get_state()
    first = [env.step(a) for a in ACTIONS[task][10:25]]
    env.reset(seed=SEED + 7)  # another draw in between
    env.set_state(state)
    second = [env.step(a) for a in ACTIONS[task][10:25]]
    for (o1, *_), (o2, *_) in zip(first, second, strict=True):
        np.testing.assert_array_equal(o1, o2)
    other = get_task(task).make_env().unwrapped
    other.reset(seed=0)
    with pytest.raises(ValueError, match="state saved with randomization"):
        other.set_state(state)


@pytest.mark.parametrize("task", ["door_open", "snap_on"])
@pytest.mark.parametrize("level", ["start", "realistic"])
@pytest.mark.slow
def test_the_experts_plan_and_succeed_from_a_jittered_start(task: str, level: str) -> None:
    # A start pose off home lengthens the approach; the exploration must still fit its step budget (the
    # snap-on's once raised "exploration plan has 31 steps") and the oracle pair must still succeed.
    from sim_envs.experts.episode import run_expert_episode

    env = get_task(task).make_env(randomization=level)
    results = [run_expert_episode(env, 1_000_000 + s) for s in range(12)]
    env.close()
    assert sum(r.success for r in results) >= 11, [r.success for r in results]

"""Snap-on env: API, determinism, geometry, the latch's physics, success criteria, experts, robustness."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_envs
from sim_envs.base_env import ACTION_HIGH
from sim_envs.experts import SnapOnExplorationExpert, SnapOnSkillExpert, run_expert_episode
from sim_envs.experts.snap_on import blind_skill
from sim_envs.tasks import snap_on
from sim_envs.tasks.snap_on import HIDDEN_HIGH, HIDDEN_LOW, SnapOnEnv, world_to_rail


class LatchProbeEnv(SnapOnEnv):
    """The env, recording the latch's deflection after every physics step (the snap is faster than the
    10 Hz control rate). Same physics: `_substeps` is the base env's hook for the physics steps."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.latch_trace: list[float] = []

    def _substeps(self, n: int) -> None:
        for _ in range(n):
            self.controller.substeps(1)
            self.latch_trace.append(self.latch_deflection)


@pytest.fixture(scope="module")
def env() -> Any:
    e = LatchProbeEnv()
    yield e
    e.close()


class OffsetSkill(SnapOnSkillExpert):
    """The oracle skill planned for a rail pose off by `offset` (x m, y m, yaw rad)."""

    def __init__(self, offset: tuple[float, float, float]) -> None:
        self.offset = np.asarray(offset)
        super().__init__()

    def reset(self, obs: np.ndarray, info: dict[str, Any], rng: np.random.Generator) -> None:
        super().reset(obs, {**info, "hidden_state": np.asarray(info["hidden_state"]) + self.offset}, rng)


def mount(env: LatchProbeEnv, seed: int, skill: Any = None) -> tuple[list[dict[str, Any]], np.ndarray]:
    """Exploration then `skill` (default: the oracle): every step's info, and the latch deflection after
    every physics step of the skill."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 7])
    infos: list[dict[str, Any]] = []
    for phase, expert in enumerate((SnapOnExplorationExpert(), skill or SnapOnSkillExpert())):
        expert.reset(obs, info, rng)
        if phase == 1:
            env.latch_trace = []
        while not expert.done:
            obs, _, term, trunc, info = env.step(expert.act(obs, info))
            infos.append(info)
            if term or trunc:
                return infos, np.asarray(env.latch_trace)
    return infos, np.asarray(env.latch_trace)


@pytest.mark.slow
def test_registered_ids_and_check_env() -> None:
    spec = sim_envs.get_task("snap_on")
    assert (spec.gym_id, spec.lerobot_gym_id) == ("Seq2Seq/SnapOn-v0", "sim_envs/SnapOnLeRobot-v0")
    env = spec.make_env(render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (240, 320, 3) and frame.std() > 1
    env.close()
    lr = spec.make_env(obs_type="lerobot")
    obs, _ = lr.reset(seed=0)
    assert set(obs) == {"agent_pos"} and obs["agent_pos"].shape == (18,)
    lr.close()


def test_same_seed_same_episode(env: SnapOnEnv) -> None:
    a, b = (run_expert_episode(env, 3) for _ in range(2))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.actions, b.actions)
    assert a.success and b.success


def test_reset_distribution_and_rest(env: SnapOnEnv) -> None:
    hidden = np.array([env.reset(seed=s)[1]["hidden_state"] for s in range(40)])
    assert np.all(hidden >= HIDDEN_LOW) and np.all(hidden <= HIDDEN_HIGH)
    assert np.all(np.ptp(hidden, axis=0) > 0.5 * (HIDDEN_HIGH - HIDDEN_LOW))
    obs, info = env.reset(seed=1)
    # the latch starts at its rest against the stop: no spring-back shakes the wrist at reset
    assert np.abs(obs[:3]).max() < 1e-3 and np.abs(obs[3:6]).max() < 5e-3
    assert not info["latched"] and not info["is_success"]
    assert abs(info["latch_deflection"]) < 2e-4


def test_geometry_constants_match_model(env: SnapOnEnv) -> None:
    m = env.model
    lip = m.geom("rail_lip_far")
    assert lip.pos[0] + lip.size[0] == pytest.approx(snap_on.LIP_EDGE)
    assert lip.pos[2] + lip.size[2] == pytest.approx(snap_on.RAIL_TOP)
    assert lip.pos[2] - lip.size[2] == pytest.approx(snap_on.LIP_BOTTOM)
    near = m.geom("rail_lip_near")
    assert near.pos[0] - near.size[0] == pytest.approx(-snap_on.LIP_EDGE)
    neighbour = m.geom("neighbour")
    assert neighbour.pos[1] + neighbour.size[1] == pytest.approx(snap_on.NEIGHBOUR_FACE_Y)
    assert m.geom("table").pos[2] + m.geom("table").size[2] == pytest.approx(snap_on.TABLE_Z)
    # EN 60715 TS35 x 7.5: 35 mm across the lips, 7.5 mm high, 1 mm lips
    assert pytest.approx(0.035) == 2 * snap_on.LIP_EDGE and pytest.approx(0.0075) == snap_on.RAIL_TOP
    assert pytest.approx(0.001) == snap_on.RAIL_TOP - snap_on.LIP_BOTTOM
    j = m.joint("panda/latch")
    assert int(j.type[0]) == int(mujoco.mjtJoint.mjJNT_SLIDE) and j.limited[0]
    assert j.stiffness[0] == snap_on.LATCH_STIFFNESS and j.range[1] == snap_on.LATCH_TRAVEL


def test_pressing_past_the_lip_latches_and_snaps(env: SnapOnEnv) -> None:
    infos, q = mount(env, seed=11)
    assert infos[-1]["is_success"] and infos[-1]["latched"]
    # the tooth had to go out past the lip's edge, then sprang back behind it: it reaches 1.3 mm under its
    # lip, less the 0.3 mm the socket sits towards the hook (its wall rests on the far lip's edge)
    reach = (snap_on.LIP_EDGE - snap_on.TOOTH_TIP_X) - (snap_on.HOOK_WALL_X - snap_on.LIP_EDGE)  # 1.0 mm
    peak = int(np.argmax(q))
    assert q[peak] > reach - 5e-5
    assert q[peak:].min() < snap_on.LATCH_CLOSED and abs(q[-1]) < snap_on.LATCH_CLOSED
    assert not any(i["latched"] for i in infos[:-1])
    assert np.all(env.data.warning.number == 0)


def test_snap_shows_in_the_wrench(env: SnapOnEnv) -> None:
    """The snap is a contact event: the wrench changes most at the step where the latch closes."""
    rec = run_expert_episode(env, 12)
    assert rec.success
    f = rec.states[:, :3]  # (T, 3)
    skill = np.flatnonzero(rec.phases == 1.0)
    jumps = np.linalg.norm(np.diff(f[skill], axis=0), axis=1)  # (n - 1,) N between consecutive frames
    deflection = rec.metrics["latch_deflection"][skill]
    assert deflection.max() > 0.3e-3  # the latch is seen open at the control rate
    assert jumps[-3:].max() > 3.0  # a jump of several newtons while the latch snaps, at the end


def test_pull_below_holding_force_keeps_it_latched(env: SnapOnEnv) -> None:
    infos, _ = mount(env, seed=13)
    assert infos[-1]["is_success"]
    state = env.get_state()
    tool = env.model.body("panda/tool").id
    try:
        env.data.xfrc_applied[tool, 2] = 50.0  # N upwards, held for 1 s (the robot's spring pulls <= 15 N)
        for _ in range(10):
            _, _, _, _, info = env.step(np.zeros(6))
            assert info["latched"], info
        # the holding force is finite: a hard pull cams the latch open (~115 N measured)
        env.set_state(state)
        env.data.xfrc_applied[tool, 2] = 250.0
        infos = [env.step(np.zeros(6))[4] for _ in range(10)]
        assert not infos[-1]["latched"]
    finally:
        env.data.xfrc_applied[tool] = 0.0


def test_crooked_or_jammed_is_a_failure(env: SnapOnEnv) -> None:
    crooked, _ = mount(env, seed=14, skill=OffsetSkill((0.0, 0.0, np.deg2rad(2.0))))
    assert not crooked[-1]["is_success"]
    assert abs(crooked[-1]["yaw_error"]) > np.deg2rad(1.0) or not crooked[-1]["latched"]
    jammed, _ = mount(env, seed=14, skill=OffsetSkill((0.012, 0.0, 0.0)))  # hook lands on the lip
    assert not any(i["latched"] for i in jammed) and not jammed[-1]["is_success"]
    far, _ = mount(env, seed=14, skill=OffsetSkill((0.0, 0.008, 0.0)))  # 8 mm along the rail
    assert not far[-1]["is_success"] and far[-1]["pos_error"] > snap_on.MAX_POS_ERROR


def test_state_restore_continues_bit_exactly(env: SnapOnEnv) -> None:
    rng = np.random.default_rng([15, 7])
    ex = SnapOnExplorationExpert()
    obs, info = env.reset(seed=15)
    ex.reset(obs, info, rng)
    while not ex.done:
        obs, *_, info = env.step(ex.act(obs, info))
    skill = SnapOnSkillExpert()
    skill.reset(obs, info, rng)
    actions = skill.plan
    state = env.get_state()
    first = [env.step(a) for a in actions]
    env.reset(seed=99)  # another rail pose and latch state in between
    env.set_state(state)
    second = [env.step(a) for a in actions]
    for (o1, r1, t1, tr1, i1), (o2, r2, t2, tr2, i2) in zip(first, second, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, tr1) == (r2, t2, tr2)
        assert i1["latch_deflection"] == i2["latch_deflection"] and i1["pos_error"] == i2["pos_error"]


@pytest.mark.slow
def test_experts_succeed_and_blind_fails(env: SnapOnEnv) -> None:
    records = [run_expert_episode(env, s) for s in range(2000, 2020)]
    assert all(r.success for r in records), [(r.seed, r.hidden_state) for r in records if not r.success]
    assert all(np.all(env.data.warning.number == 0) for _ in records)
    blind = sum(run_expert_episode(env, s, skill=blind_skill()).success for s in range(2000, 2020))
    assert blind <= 3  # 7/200 in bench/bench_env.py


def test_exploration_is_blind_and_reveals_the_pose(env: SnapOnEnv) -> None:
    """Same actions whatever the rail pose; the contacts it makes depend on the pose: x at the first touch,
    yaw along the slide, the position along the rail where the neighbour stops it."""
    plans, first_touch, slope, stop_y, hidden = [], [], [], [], []
    for seed in range(3000, 3012):
        obs, info = env.reset(seed=seed)
        ex = SnapOnExplorationExpert(variation=0.0)
        ex.reset(obs, info, np.random.default_rng(0))
        plans.append(ex.plan)
        states = []
        while not ex.done:
            states.append(obs)
            obs, *_, info = env.step(ex.act(obs, info))
        s = np.array(states)  # (T, 18)
        touching = np.flatnonzero(np.linalg.norm(s[:, :3], axis=1) > 5.0)
        assert touching.size > 5, "the exploration must touch the rail"
        first_touch.append(s[touching[0], 6])
        slide = s[touching[2:-3]]
        slope.append(np.polyfit(slide[:, 7], slide[:, 6], 1)[0])  # dx/dy of the EE along the slide
        stop_y.append(s[-1, 7])
        hidden.append(info["hidden_state"])
    for p in plans[1:]:
        np.testing.assert_array_equal(p, plans[0])
    h = np.array(hidden)
    assert np.corrcoef(first_touch, h[:, 0] - np.tan(h[:, 2]) * 0.04)[0, 1] > 0.9
    assert np.corrcoef(slope, np.tan(h[:, 2]))[0, 1] < -0.9  # the edge runs at the rail's yaw
    assert np.corrcoef(stop_y, h[:, 1])[0, 1] > 0.9


def test_socket_pose_in_rail_frame(env: SnapOnEnv) -> None:
    env.reset(seed=5)
    centre, yaw, tilt = env.socket_pose_in_rail()
    tcp = env.data.site_xpos[env.model.site("panda/tcp").id]
    np.testing.assert_allclose(centre, world_to_rail(env.hidden_state, tcp), atol=1e-12)
    assert yaw == pytest.approx(-float(env.hidden_state[2]), abs=1e-4) and tilt < 1e-3


@pytest.mark.slow
def test_random_bound_actions_no_warning_or_blow_up(env: SnapOnEnv) -> None:
    """10,000 random steps at the action bounds: no NaN, no MuJoCo warning, no blow-up."""
    rng = np.random.default_rng(0)
    steps = 0
    while steps < 10_000:
        env.reset(seed=int(rng.integers(1 << 30)))
        for _ in range(100):
            obs, _, term, trunc, info = env.step(rng.choice([-1.0, 1.0], size=6) * ACTION_HIGH)
            steps += 1
            assert np.all(np.isfinite(obs)) and not info["sim_unstable"], steps
            assert np.all(env.data.warning.number == 0), env.data.warning.number
            if term or trunc:
                break

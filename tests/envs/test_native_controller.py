"""Compiled impedance controller (sim_envs/_impedance.c) against the Python reference (compute()).

The native tests are skipped when the extension is not built, unless SEQ2SEQ_REQUIRE_NATIVE=1 (set by
.ci/run): then `test_extension_is_built` fails with the reason and the native tests fail instead of skipping.
"""

from __future__ import annotations

import copy
import ctypes
import os
import pickle
import re
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim_envs import native_controller as nc
from sim_envs.base_env import ACTION_HIGH
from sim_envs.experts import DoorSkillExpert, ExplorationExpert
from sim_envs.robot import ImpedanceController, rotvec_to_mat
from sim_envs.tasks.door_open import DoorOpenEnv

STATUS = nc.native_status()
REQUIRED = os.environ.get(nc.ENV_REQUIRE) == "1"
needs_native = pytest.mark.skipif(
    not STATUS.available and not REQUIRED,
    reason=f"compiled controller not available ({STATUS.reason}); build it with `pip install -e .`",
)


@pytest.fixture(scope="module")
def python_env() -> DoorOpenEnv:
    env = DoorOpenEnv(native_controller=False)
    assert not env.controller.native
    yield env
    env.close()


@pytest.fixture(scope="module")
def native_env() -> DoorOpenEnv:
    if not STATUS.available and not REQUIRED:
        pytest.skip(f"compiled controller not available ({STATUS.reason})")
    env = DoorOpenEnv(native_controller=True)
    assert env.controller.native
    yield env
    env.close()


@pytest.fixture()
def pair(native_env: DoorOpenEnv, python_env: DoorOpenEnv) -> tuple[DoorOpenEnv, DoorOpenEnv]:
    """(native, python) envs on the same model."""
    return native_env, python_env


def _env(request: pytest.FixtureRequest, native: bool) -> DoorOpenEnv:
    env: DoorOpenEnv = request.getfixturevalue("native_env" if native else "python_env")
    return env


def test_extension_is_built() -> None:
    if not REQUIRED and not STATUS.available:
        pytest.skip(f"{nc.ENV_REQUIRE} is not set and the extension is not built: {STATUS.reason}")
    assert STATUS.available, f"{nc.ENV_REQUIRE}=1 but the compiled controller is unusable: {STATUS.reason}"
    import sim_envs._impedance as ext

    abi, size, fields = ext.layout()
    assert (abi, size) == (nc.ABI_VERSION, ctypes.sizeof(nc.ImpedanceCtx))
    assert [f for f, _ in fields] == [f for f, _ in nc.ImpedanceCtx._fields_]


def _saturating_state(en: DoorOpenEnv, ep: DoorOpenEnv) -> None:
    """Same state in both envs: in contact-free motion with velocities, far from the home posture, with a
    target far enough that the position (x, y) and rotation springs saturate."""
    en.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(6):
        en.step(rng.uniform(-1, 1, 6) * ACTION_HIGH)
    ep.reset(seed=5)
    ep.set_state(en.get_state())
    R = en.data.site_xmat[en._tcp].reshape(3, 3)
    pos = en.data.site_xpos[en._tcp] + np.array([0.1, -0.04, 0.01])
    mat = rotvec_to_mat(np.array([0.4, 0.0, 0.2])) @ R
    for env in (en, ep):
        env.controller.set_target(pos, mat)
    ctl = ep.controller
    assert np.sum(np.abs(pos - ctl.site_pos) > ctl.emax_pos) >= 2  # per-axis saturation active
    assert np.linalg.norm([0.4, 0.0, 0.2]) > ctl.emax_rot  # norm saturation active
    assert np.abs(ctl.q - ctl.q_home).max() > 0.05 and np.abs(ctl.qd).max() > 1e-3  # nullspace terms active


def test_one_native_substep_equals_compute(pair: tuple[DoorOpenEnv, DoorOpenEnv]) -> None:
    en, ep = pair
    _saturating_state(en, ep)
    m, d = ep.model, ep.data
    mujoco.mj_step1(m, d)  # the reference: one step by hand, torque from compute()
    tau = ep.controller.compute().copy()
    wrench = ep.controller.wrench.copy()
    d.ctrl[:] = tau
    mujoco.mj_step2(m, d)
    assert en.controller.substeps(1) == 1
    scale = np.abs(tau).max()
    assert scale > 1.0
    np.testing.assert_allclose(en.data.ctrl, tau, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(en.controller.tau, tau, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(en.controller.wrench, wrench, rtol=0, atol=1e-12 * np.abs(wrench).max())
    np.testing.assert_allclose(en.data.qpos, d.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(en.data.qvel, d.qvel, rtol=0, atol=1e-12)


def test_native_and_python_substeps_agree(pair: tuple[DoorOpenEnv, DoorOpenEnv]) -> None:
    en, ep = pair
    _saturating_state(en, ep)
    assert en.controller.substeps(100) == ep.controller.substeps(100) == 100
    np.testing.assert_allclose(en.data.qpos, ep.data.qpos, rtol=0, atol=1e-10)
    np.testing.assert_allclose(en.data.qvel, ep.data.qvel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(en.data.ctrl, ep.data.ctrl, rtol=0, atol=1e-9)


def _expert_run(env: DoorOpenEnv, seed: int) -> tuple[np.ndarray, float, np.ndarray, bool, np.ndarray]:
    """Exploration then skill (as run_expert_episode): qpos after the exploration, its peak contact force,
    the observations, success and the final qpos."""
    rng = np.random.default_rng([seed, 7])
    obs, info = env.reset(seed=seed)
    states, force, success = [obs], 0.0, False
    explore_q = np.zeros(0)
    for expert in (ExplorationExpert(), DoorSkillExpert()):
        expert.reset(obs, info, rng)
        while not expert.done and not success:
            obs, _, term, trunc, info = env.step(expert.act(obs, info))
            states.append(obs)
            success = bool(info["is_success"])
            if isinstance(expert, ExplorationExpert):
                force = max(force, info["contact_force"])
            if term or trunc:
                break
        if not explore_q.size:
            explore_q = env.data.qpos.copy()
    return explore_q, force, np.array(states), success, env.data.qpos.copy()


@pytest.mark.parametrize("seed", [0, 23])
def test_expert_episode_same_under_both_paths(pair: tuple[DoorOpenEnv, DoorOpenEnv], seed: int) -> None:
    en, ep = pair
    qn, fn, sn, okn, endn = _expert_run(en, seed)
    qp, fp, sp, okp, endp = _expert_run(ep, seed)
    assert fp > 5.0  # the exploration touched the door: the comparison covers contact
    np.testing.assert_allclose(qn, qp, rtol=0, atol=1e-8)
    assert okn and okp and sn.shape == sp.shape
    np.testing.assert_allclose(sn, sp, rtol=0, atol=1e-4)  # float32 observations, forces up to ~30 N
    np.testing.assert_allclose(endn, endp, rtol=0, atol=1e-8)
    assert fn == pytest.approx(fp, abs=1e-4)


@pytest.mark.parametrize("native", [True, False])
def test_set_target_is_honoured(request: pytest.FixtureRequest, native: bool) -> None:
    env = _env(request, native)
    env.reset(seed=1)
    ctl = env.controller
    p0, R0 = ctl.site_pos.copy(), ctl.site_mat.reshape(3, 3).copy()
    ctl.substeps(10)  # the native context exists from here on: later targets must reach it
    for goal in (p0 + np.array([0.0, 0.02, 0.0]), p0 + np.array([0.015, -0.01, -0.01])):
        ctl.set_target(goal, R0)
        ctl.substeps(750)  # 1.5 s
        assert np.linalg.norm(ctl.site_pos - goal) < 2e-3, (goal, ctl.site_pos)


@needs_native
def test_env_var_forces_python_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(nc.ENV_NATIVE, "0")
    with warnings.catch_warnings():
        warnings.simplefilter("error", nc.NativeControllerWarning)  # a choice, not a fallback: no warning
        env = DoorOpenEnv()
    assert not env.controller.native
    env.reset(seed=0)
    env.step(np.zeros(6))
    assert env.controller._loop is None  # the C loop was never set up
    monkeypatch.delenv(nc.ENV_NATIVE)
    env2 = DoorOpenEnv()
    assert env2.controller.native
    env2.reset(seed=0)
    env2.step(np.zeros(6))
    assert env2.controller._loop is not None


def test_missing_extension_falls_back_with_one_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(
        nc, "native_status", lambda: nc.NativeStatus(False, "sim_envs._impedance is not built")
    )
    monkeypatch.setattr(nc, "_warned", False)
    monkeypatch.delenv(nc.ENV_NATIVE, raising=False)
    with pytest.warns(nc.NativeControllerWarning) as record:
        envs = [DoorOpenEnv(), DoorOpenEnv()]
    assert len(record) == 1
    message = str(record[0].message)
    assert "not built" in message and "pip install -e ." in message and nc.ENV_NATIVE in message
    assert not any(e.controller.native for e in envs)
    envs[0].reset(seed=0)
    obs = envs[0].step(np.zeros(6))[0]
    assert np.all(np.isfinite(obs))
    with pytest.raises(RuntimeError, match=re.escape("requested but sim_envs._impedance is not built")):
        DoorOpenEnv(native_controller=True)


def test_stale_context_is_rebuilt(native_env: DoorOpenEnv) -> None:
    en = native_env
    en.reset(seed=2)
    en.step(np.full(6, 0.01))
    d1 = en.data
    ctl = ImpedanceController(en.model, d1, en.gains, native=True)
    ctl.set_target(ctl.site_pos + np.array([0.0, 0.01, 0.0]), ctl.site_mat.reshape(3, 3))
    ctl.substeps(3)
    loop = ctl._loop
    assert loop is not None
    # Replace the data by a copy: the loop must step the copy, never the old MjData's memory.
    d2 = copy.copy(d1)
    ref = copy.copy(d1)
    t1 = d1.time
    ctl.data = d2
    ctl.substeps(20)
    assert ctl._loop is not loop and d1.time == t1 and d2.time > t1
    py = ImpedanceController(en.model, ref, en.gains, native=False)
    py.set_target(ctl.target_pos, ctl.target_mat)
    py.substeps(20)
    np.testing.assert_allclose(d2.qpos, ref.qpos, rtol=0, atol=1e-12)
    # A changed copied gain rebuilds the context too.
    loop = ctl._loop
    ctl.kn = 0.0
    ctl.substeps(1)
    assert ctl._loop is not loop and ctl._loop is not None and ctl._loop.ctx.kn == 0.0


@pytest.mark.parametrize("native", [True, False])
def test_pickled_env_continues_identically(request: pytest.FixtureRequest, native: bool) -> None:
    env = _env(request, native)
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    for _ in range(3):
        env.step(rng.uniform(-1, 1, 6) * ACTION_HIGH)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.controller.native == native
    assert np.shares_memory(clone.controller.qd, clone.data.qvel)
    for _ in range(5):
        a = rng.uniform(-1, 1, 6) * ACTION_HIGH
        np.testing.assert_array_equal(env.step(a)[0], clone.step(a)[0])
    np.testing.assert_array_equal(env.data.qpos, clone.data.qpos)


@pytest.mark.parametrize("native", [True, False])
def test_stop_on_nonfinite(
    request: pytest.FixtureRequest, native: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its bad-ctrl warning to ./MUJOCO_LOG.TXT
    env = _env(request, native)
    env.reset(seed=0)
    ctl = env.controller
    ctl.target_pos[0] = np.nan
    assert ctl.substeps(10, stop_on_nonfinite=True) == 1
    if native:
        assert ctl._loop is not None and ctl._loop.nonfinite_step == 0
    assert ctl.substeps(10) == 10  # by default the loop goes on, the env checks stability afterwards
    env.reset(seed=0)


@needs_native
def test_mujoco_error_raises_like_python() -> None:
    """An mju_error inside mj_step (here a stack overflow in a model with a tiny arena) raises
    mujoco.FatalError at the same step in both paths, instead of ending the process; the hook is restored."""

    class TinyArena(DoorOpenEnv):
        def _build_spec(self) -> mujoco.MjSpec:
            spec = super()._build_spec()
            spec.memory = 6000  # bytes: enough for free motion, not for the contacts of an episode
            return spec

    from sim_envs.experts import run_expert_episode

    where = []
    for native in (True, False):
        env = TinyArena(native_controller=native)
        with pytest.raises(mujoco.FatalError, match="mj_stackAlloc: out of memory"):
            run_expert_episode(env, 0)
        where.append((env._elapsed, env.data.time))
    assert where[0] == where[1]
    hook = ctypes.c_void_p.in_dll(ctypes.CDLL(str(nc.libmujoco_path())), "mju_user_error")
    assert hook.value is None
    ok = DoorOpenEnv(native_controller=True)
    ok.reset(seed=0)
    ok.step(np.zeros(6))  # the native loop still works after an error

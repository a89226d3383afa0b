"""The plugin's franky backend against franky-sim (a libfranka-protocol server backed by MuJoCo, started
on a free loopback address, one per test session): connect, read the 18-D state, stream targets, trip the
limits that the protocol simulator can produce (workspace, cone, per-step, speed; force through the
loopback Net F/T fake, since franky-sim reports a zero external wrench), recover, dry run, homing, the
record command; and the observation of the simulator task env and of franky-sim agree in layout, units
and frames.

franky-sim does not implement libfranka's guiding mode (command 6: its server thread dies with a
KeyError), so kinesthetic recording with a moving arm is tested with the fake arm (test_kinesthetic.py)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from dataset_tools import schema
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate
from lerobot_robot_franka_seq2seq import (
    FrankaSeq2Seq,
    FrankaSeq2SeqConfig,
    NetFTConfig,
    RobotStoppedError,
    SafetyConfig,
    SafetyLimitError,
    WrenchConfig,
)
from lerobot_robot_franka_seq2seq.franka_seq2seq import ACTION_KEYS, OBS_KEYS, schema_name

pytestmark = pytest.mark.usefixtures("franky_sim_server")  # skips, with the reason, without the extra

REPO = Path(__file__).resolve().parents[2]
ZERO = dict.fromkeys(ACTION_KEYS, 0.0)
DT = 0.1  # s, the dataset's 10 Hz


def _config(host: str, **kw) -> FrankaSeq2SeqConfig:
    return FrankaSeq2SeqConfig(robot_ip=host, realtime="ignore", **kw)


@pytest.fixture
def make_robot(franky_sim_server) -> Iterator:
    robots: list[FrankaSeq2Seq] = []

    def make(**kw) -> FrankaSeq2Seq:
        robot = FrankaSeq2Seq(_config(franky_sim_server, **kw))
        robot.connect()
        robots.append(robot)
        return robot

    yield make
    for r in robots:
        r.disconnect()


def _state(robot: FrankaSeq2Seq) -> np.ndarray:
    return np.array(list(robot.get_observation().values()))  # (18,)


def _stream(robot: FrankaSeq2Seq, n: int, **components: float) -> list[np.ndarray]:
    states = []
    for _ in range(n):
        t0 = time.monotonic()
        states.append(_state(robot))
        robot.send_action({**ZERO, **{f"{k}.pos": v for k, v in components.items()}})
        time.sleep(max(0.0, DT - (time.monotonic() - t0)))
    return states


def _settle(robot: FrankaSeq2Seq, seconds: float = 1.0) -> np.ndarray:
    time.sleep(seconds)
    return _state(robot)


def test_connect_reads_the_18d_state(make_robot):
    robot = make_robot()
    obs = robot.get_observation()
    assert list(obs) == list(OBS_KEYS)
    assert [schema_name(k) for k in obs] == list(schema.STATE_NAMES)
    s = np.array(list(obs.values()))
    assert s.shape == (schema.STATE_DIM,) and np.all(np.isfinite(s))
    np.testing.assert_allclose(s[schema.WRENCH_SLICE], 0.0, atol=1e-6)  # franky-sim: no external wrench
    np.testing.assert_allclose(s[9:12], 0.0, atol=0.02)  # R_ref = the orientation at connect
    assert 0.3 < s[6] < 0.8 and abs(s[7]) < 0.3 and 0.1 < s[8] < 0.8  # a Panda's reach, metres
    assert np.linalg.norm(s[schema.VELOCITY_SLICE]) < 0.05


@pytest.mark.slow  # real-time motion / a subprocess: > 2 s
def test_streamed_targets_move_the_arm(make_robot):
    robot = make_robot()
    start = _settle(robot, 0.5)
    states = _stream(robot, 8, dy=0.005)  # 4 cm along base +y at 10 Hz
    end = _settle(robot)
    dy = end[7] - start[7]
    assert 0.025 < dy < 0.05, f"moved {dy:.4f} m along y for 0.04 m of targets"
    assert max(s[13] for s in states) > 0.01  # vy > 0 while it moves, m/s
    _stream(robot, 8, dy=-0.005)  # back, for the next tests


def test_workspace_trips_stops_and_recovers(make_robot):
    robot = make_robot()
    z = _state(robot)[8]
    robot.config.safety = SafetyConfig(workspace_high=(0.8, 0.45, float(z) + 0.015))
    with pytest.raises(SafetyLimitError, match=re.escape("safety limit workspace_high: target z")):
        _stream(robot, 3, dz=0.01)
    assert not robot.backend.is_tracking
    with pytest.raises(RobotStoppedError):
        robot.send_action(ZERO)
    robot.config.safety = SafetyConfig()
    robot.recover()
    _stream(robot, 2, dz=-0.005)
    assert robot.backend.is_tracking


def test_per_step_and_cone_trip(make_robot):
    robot = make_robot(safety=SafetyConfig(cone_half_angle=0.04))
    with pytest.raises(SafetyLimitError, match="max_action_step"):
        robot.send_action({**ZERO, "dx.pos": 0.05})
    robot.recover()
    with pytest.raises(SafetyLimitError, match="cone_half_angle"):
        _stream(robot, 2, dry=0.03)
    assert not robot.backend.is_tracking


def test_speed_limit_trips_on_the_measured_twist(make_robot):
    robot = make_robot(safety=SafetyConfig(max_linear_speed=0.01))
    with pytest.raises(SafetyLimitError, match=re.escape("safety limit max_linear_speed")):
        _stream(robot, 10, dx=0.01)
    assert not robot.backend.is_tracking
    robot.config.safety = SafetyConfig()
    robot.recover()
    _stream(robot, 6, dx=-0.01)  # back


def test_force_limit_through_the_netft_fake(franky_sim_server, netft_server):
    cfg = _config(
        franky_sim_server,
        wrench=WrenchConfig(
            source="ati_netft", netft=NetFTConfig(host="127.0.0.1", port=netft_server.port, bias_samples=3)
        ),
    )
    robot = FrankaSeq2Seq(cfg)
    netft_server.wrench[:] = [0.0, 0.0, 8.0, 0.0, 0.0, 0.0]  # the tool's weight, tared away
    robot.connect()
    try:
        np.testing.assert_allclose(_state(robot)[:6], 0.0, atol=1e-5)
        netft_server.wrench[0] = 45.0
        with pytest.raises(SafetyLimitError, match=re.escape("|force| is 45 N, the limit is 40 N")):
            robot.get_observation()
        assert not robot.backend.is_tracking
    finally:
        robot.disconnect()


def test_dry_run_does_not_move(make_robot):
    robot = make_robot(dry_run=True)
    start = _state(robot)
    _stream(robot, 5, dx=0.01)
    end = _settle(robot, 0.3)
    assert np.linalg.norm(end[6:9] - start[6:9]) < 1e-3
    assert len(robot.dry_run_targets) == 5
    np.testing.assert_allclose(robot.dry_run_targets[-1][0] - start[6], 0.05, atol=2e-3)


@pytest.mark.slow  # real-time motion / a subprocess: > 2 s
def test_observation_agrees_with_the_simulator_task(make_robot):
    """Same names, units and frames: from rest, the same targets (+3 cm along z, up and away from any
    object, then a 0.1 rad turn about the reference's z) show in both observations as the same change of
    the same components, with the same signs of velocity, within the two controllers' tracking error."""
    from sim_envs.tasks.registry import get_task

    env = get_task("door_open").make_env()
    try:
        sim0, _ = env.reset(seed=0)
        sim_states = [np.asarray(sim0, dtype=np.float64)]
        for a in [[0, 0, 0.01, 0, 0, 0]] * 3 + [[0, 0, 0, 0, 0, 0.02]] * 5 + [[0] * 6] * 10:
            obs, *_ = env.step(np.asarray(a, dtype=np.float32))
            sim_states.append(np.asarray(obs, dtype=np.float64))
    finally:
        env.close()
    robot = make_robot()
    r0 = _settle(robot, 0.3)
    real = _stream(robot, 3, dz=0.01) + _stream(robot, 5, drz=0.02) + _stream(robot, 10)
    r1 = _settle(robot)
    s0, s1 = sim_states[0], sim_states[-1]
    assert s0.shape == r0.shape == (schema.STATE_DIM,)
    for name, (lo, hi) in {"z": (0.02, 0.035), "rz": (0.07, 0.11)}.items():
        i = schema.STATE_NAMES.index(name)
        assert lo < s1[i] - s0[i] < hi, f"simulator {name} moved {s1[i] - s0[i]:.4f}"
        assert lo < r1[i] - r0[i] < hi, f"franky-sim {name} moved {r1[i] - r0[i]:.4f}"
    # the other components stay put, within the tracking error (franky-sim's arm sags ~0.02 rad in ry at
    # 40 N m/rad, the simulator's rotational stiffness)
    for name, tol in (("x", 0.015), ("y", 0.015), ("rx", 0.03), ("ry", 0.03)):
        i = schema.STATE_NAMES.index(name)
        assert abs(s1[i] - s0[i]) < tol and abs(r1[i] - r0[i]) < tol, name
    vz = schema.STATE_NAMES.index("vz")
    wz = schema.STATE_NAMES.index("wz")
    assert max(s[vz] for s in sim_states[:5]) > 0.01 and max(s[vz] for s in real[:5]) > 0.01
    # +rz turns about the reference's tool axis, which points down in both: wz (world/base frame) < 0
    assert min(s[wz] for s in sim_states[3:10]) < -0.02 and min(s[wz] for s in real[3:10]) < -0.02
    _stream(robot, 3, dz=-0.01)


@pytest.mark.slow  # real-time motion on the simulator: seconds
def test_homing_moves_to_the_home_pose_then_holds(franky_sim_server):
    probe = FrankaSeq2Seq(_config(franky_sim_server))
    probe.connect()
    start = probe.backend.read()
    probe.disconnect()
    home = start.position + np.array([0.0, 0.04, -0.03])
    robot = FrankaSeq2Seq(_config(franky_sim_server, home_position=tuple(float(v) for v in home)))
    robot.connect()
    try:
        reached = robot.backend.read()
        assert np.linalg.norm(reached.position - home) < 0.01, (reached.position, home)
        assert robot.backend.is_tracking
        np.testing.assert_allclose(robot.target[:3], reached.position, atol=2e-3)
    finally:
        robot.disconnect()
    back = FrankaSeq2Seq(_config(franky_sim_server, home_position=tuple(float(v) for v in start.position)))
    back.connect()
    back.disconnect()


@pytest.mark.slow  # real-time motion / a subprocess: > 2 s
def test_record_command_in_dry_run_with_the_keyboard(franky_sim_server, tmp_path):
    """seq2seq-franka-record end to end against franky-sim, keys on stdin: two episodes (Enter = start,
    skill, end), in dry run (franky-sim has no guiding: the arm stays still, every action is zero)."""
    root = tmp_path / "dry"
    cmd = [
        sys.executable, "-m", "lerobot_robot_franka_seq2seq.kinesthetic", f"--root={root}", "--episodes=2",
        f"--robot.robot_ip={franky_sim_server}", "--robot.realtime=ignore", "--robot.dry_run=true",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(
        cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env
    )
    assert proc.stdin is not None and proc.stdout is not None
    killer = threading.Timer(120.0, proc.kill)  # bounded, whatever happens
    killer.start()
    lines: list[bytes] = []
    try:
        for _ in range(2):  # each episode: wait for the prompt, then the three keys
            while b"put the arm at the start pose" not in (line := proc.stdout.readline()):
                lines.append(line)
                assert line, b"".join(lines).decode()[-3000:]
            for pause in (0.6, 0.6, 0.3):  # start, skill (after ~6 frames), end (after ~6 more)
                proc.stdin.write(b"\n")
                proc.stdin.flush()
                time.sleep(pause)
        out, _ = proc.communicate(timeout=60)
    finally:
        killer.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out.decode()[-3000:]
    report = validate(root)
    assert report.ok, report.table()
    episodes = read_episodes(root)
    assert len(episodes) == 2 and all(e.n_exploration >= 2 and e.n_skill >= 2 for e in episodes)
    assert all(np.abs(e.actions).max() < 1e-3 for e in episodes)  # dry run: nothing moved

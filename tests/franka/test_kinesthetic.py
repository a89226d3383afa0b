"""Kinesthetic recording through the plugin interface with the fake arm moved by a scripted hand (franky-sim
has no hand to guide it, and no libfranka guiding mode): five demonstrations -> a dataset that
`seq2seq-dataset validate` accepts, the exploration/skill split where the operator marked it, the actions
the measured pose differences; refused episodes (too fast, one part only) are named and not counted."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dataset_tools import schema
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate
from lerobot_robot_franka_seq2seq import FrankaSeq2Seq, FrankaSeq2SeqConfig
from lerobot_robot_franka_seq2seq.franka_seq2seq import ACTION_KEYS
from lerobot_robot_franka_seq2seq.kinesthetic import (
    EpisodeRefusedError,
    ScriptedMarker,
    episode_from_states,
    record_kinesthetic,
)
from tests.franka.fakes import FakeArm

N_EXPLORE, N_SKILL = 12, 9


def _hand(start: np.ndarray, explore_step: np.ndarray, skill_step: np.ndarray) -> list[np.ndarray]:
    path, p = [], start.copy()
    for k in range(N_EXPLORE + N_SKILL):
        p = p + (explore_step if k < N_EXPLORE else skill_step)
        path.append(p.copy())
    return path


def _events(n_episodes: int, offset: int = 0) -> dict[int, str]:
    """Poll indices: `start`, then one poll per frame: `skill` on frame N_EXPLORE, `end` on the last."""
    events, k = {}, offset
    for _ in range(n_episodes):
        events[k] = "start"
        events[k + 1 + N_EXPLORE] = "skill"
        events[k + N_EXPLORE + N_SKILL] = "end"
        k += 1 + N_EXPLORE + N_SKILL
    return events


class HandArm(FakeArm):
    """The fake arm, with the next episode's hand path loaded whenever guiding starts."""

    def __init__(self, paths: list[list[np.ndarray]]) -> None:
        super().__init__()
        self.paths = paths

    def start_guiding(self) -> None:
        super().start_guiding()
        self.hand = self.paths.pop(0) if self.paths else []


def test_five_demonstrations_make_a_valid_dataset(tmp_path):
    slow = [np.array([0.0, -0.004, 0.0]), np.array([0.006, 0.0, -0.002])]
    arm = HandArm([])
    arm.paths = [_hand(arm.position + np.array([0, 0.01 * k, 0]), *slow) for k in range(5)]
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=arm)
    robot.connect()
    try:
        root = record_kinesthetic(robot, ScriptedMarker(_events(5)), tmp_path / "real", 5, pace=False)
    finally:
        robot.disconnect()
    report = validate(root)
    assert report.ok, report.table()
    episodes = list(read_episodes(root))
    assert len(episodes) == 5
    for ep in episodes:
        assert ep.n_exploration == N_EXPLORE and ep.n_skill == N_SKILL
        poses = ep.states[:, schema.POSE_SLICE]
        np.testing.assert_allclose(ep.actions[:-1], np.diff(poses, axis=0), atol=1e-6)
        np.testing.assert_allclose(ep.actions[-1], 0.0)
        np.testing.assert_allclose(np.cumsum(ep.actions, 0)[:-1], poses[1:] - poses[0], atol=1e-5)
    info = json.loads((root / schema.DATASET_SIDECAR).read_text())
    assert info["reference_quaternion"] == [float(v) for v in robot.q_ref]
    assert info["wrench_frame"].startswith("base frame") and info["refused_episodes"] == 0
    rows = schema.read_episode_sidecar(root)
    assert [r["wrench_frame"] for r in rows] == ["base"] * 5


def test_too_fast_and_one_part_episodes_are_refused_not_counted(tmp_path):
    arm = HandArm([])
    fast = _hand(arm.position, np.array([0.0, -0.03, 0.0]), np.array([0.006, 0.0, 0.0]))
    slow = _hand(arm.position, np.array([0.0, -0.004, 0.0]), np.array([0.006, 0.0, 0.0]))
    arm.paths = [fast, slow]
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=arm)
    robot.connect()
    try:
        root = record_kinesthetic(robot, ScriptedMarker(_events(2)), tmp_path / "real", 1, pace=False)
    finally:
        robot.disconnect()
    assert len(list(read_episodes(root))) == 1
    assert json.loads((root / schema.DATASET_SIDECAR).read_text())["refused_episodes"] == 1
    states = np.zeros((4, schema.STATE_DIM))
    with pytest.raises(
        EpisodeRefusedError, match=re.escape("4 exploration and 0 skill frames, expected both")
    ):
        episode_from_states(states, np.zeros(4), (0.02,) * 6, "ep")
    states[2, 7] = -0.03
    with pytest.raises(EpisodeRefusedError, match=re.escape("frame 1 moved -0.03 m in dy in one step")):
        episode_from_states(states, np.array([0, 0, 1, 1]), (0.02,) * 6, "ep")


def test_guiding_refuses_actions_and_keeps_the_limits():
    arm = FakeArm()
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=arm)
    robot.connect()
    try:
        robot.start_guiding()
        assert arm.guiding
        with pytest.raises(RuntimeError, match="while guiding"):
            robot.send_action(dict.fromkeys(ACTION_KEYS, 0.0))
        robot.start_episode()
        assert arm.tracking and not arm.guiding
    finally:
        robot.disconnect()

"""lerobot-rollout (LeRobot 0.7) runs a Seq2Seq checkpoint on a task as LeRobot's sim robot
(`--robot.type=sim --robot.env.type=door_open`), end to end through its own entry point, plugin discovery
included, and records what it did (`--strategy.type=episodic`): the recorded actions open with one of the
checkpoint's bank explorations, replayed from the robot's start pose, as seq2seq-eval runs the policy."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import lerobot_policy_seq2seq  # noqa: F401  registers the policy types and the env configs
from dataset_tools import schema
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy

REPO = Path(__file__).resolve().parents[2]
LEROBOT_ROLLOUT = shutil.which("lerobot-rollout") or str(Path(sys.executable).parent / "lerobot-rollout")
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
EPISODE_S = 8  # wall seconds of the recorded episode (the loop runs at up to 10 Hz: at most 80 frames)


@pytest.mark.slow
def test_lerobot_rollout_runs_seq2seq_on_the_sim_robot_and_records_it(
    seq2seq_ckpt: Path, tmp_path: Path
) -> None:
    root = tmp_path / "rollout_door"
    cmd = [
        LEROBOT_ROLLOUT, "--strategy.type=episodic", f"--policy.path={seq2seq_ckpt}", "--policy.device=cpu",
        "--robot.type=sim", "--robot.env.type=door_open",
        "--robot.env.render_width=32", "--robot.env.render_height=24",  # the recorded camera: small frames
        "--fps=10", "--dataset.fps=10", "--dataset.repo_id=local/rollout_door", f"--dataset.root={root}",
        "--dataset.num_episodes=1", f"--dataset.episode_time_s={EPISODE_S}", "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false", "--dataset.single_task=open the door",
    ]  # fmt: skip
    r = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]

    ds = LeRobotDataset("local/rollout_door", root=root)
    assert ds.num_episodes == 1 and ds.meta.robot_type == schema.ROBOT_TYPE
    assert ds.features[schema.OBS_STATE]["names"] == list(schema.STATE_NAMES)
    assert ds.features[schema.ACTION]["names"] == list(schema.ACTION_NAMES)
    n = ds.num_frames
    assert 5 <= n <= 10 * EPISODE_S + 1, n
    actions = torch.stack([ds[i][schema.ACTION] for i in range(n)])  # (n, 6)
    states = torch.stack([ds[i][schema.OBS_STATE] for i in range(n)])  # (n, 18)
    assert not torch.equal(states[0], states[-1]), "the sim robot did not move"
    # The episode opens with one of the bank's explorations, sent as the bank holds it (the robot starts at
    # the explorations' start pose: no homing).
    bank_actions, bank_lengths, _ = Seq2SeqPolicy.from_pretrained(seq2seq_ckpt).exploration_bank()
    T = min(n, int(bank_lengths.min()))
    matches = [
        k for k in range(len(bank_lengths)) if torch.allclose(bank_actions[k, :T], actions[:T], atol=1e-6)
    ]
    assert matches, f"the first {T} recorded actions are none of the bank's explorations: {actions[:3]}"

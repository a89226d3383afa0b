"""Record -> train -> deploy, every step through the command a user runs: five kinesthetic demonstrations
through the plugin (the fake arm moved by a scripted hand: franky-sim cannot be guided), `lerobot-train`
on them, then `lerobot-rollout --robot.type=franka_seq2seq` against franky-sim on loopback (a separate
process, discovered by LeRobot's plugin mechanism), homing first; the recorded rollout opens with one of
the bank's explorations and the arm followed it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from dataset_tools import schema
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate
from lerobot_robot_franka_seq2seq import FrankaSeq2Seq, FrankaSeq2SeqConfig
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import SafetyConfig
from lerobot_robot_franka_seq2seq.deploy import DeployConfig, deploy
from lerobot_robot_franka_seq2seq.franka_seq2seq import schema_name
from lerobot_robot_franka_seq2seq.kinesthetic import ScriptedMarker, record_kinesthetic
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from tests.franka.test_kinesthetic import HandArm, _events, _hand

# These tests run the policy's episodes, not the speed limit (test_safety.py and test_franky_sim.py
# trip it): on this loaded 2-core machine a late control period can push a 0.02 m step past 0.25 m/s.
LOOSE_SPEED = 1.0  # m/s

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
LEROBOT_TRAIN = shutil.which("lerobot-train") or str(BIN / "lerobot-train")
LEROBOT_ROLLOUT = shutil.which("lerobot-rollout") or str(BIN / "lerobot-rollout")
ENV = {
    **os.environ,
    "HF_HUB_OFFLINE": "1",
    "OMP_NUM_THREADS": "1",
    "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
}
EPISODE_S = 5


def _run(cmd: list[str], cwd: Path) -> None:
    r = subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=420)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-4000:]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Five kinesthetic demonstrations (the fake arm) and a checkpoint lerobot-train made from them."""
    tmp_path = tmp_path_factory.mktemp("franka_pipeline")
    # 1. record five demonstrations (seq2seq-franka-record's loop, fake arm)
    arm = HandArm([])
    explore, skill = np.array([0.0, -0.004, 0.0]), np.array([0.005, 0.0, -0.002])
    arm.paths = [_hand(arm.position, explore * (1 + 0.1 * k), skill) for k in range(5)]
    robot = FrankaSeq2Seq(FrankaSeq2SeqConfig(), backend=arm)
    robot.connect()
    try:
        data = record_kinesthetic(robot, ScriptedMarker(_events(5)), tmp_path / "real_demo", 5, pace=False)
    finally:
        robot.disconnect()
    assert validate(data).ok

    # 2. train (a few steps of a small model: this checks the pipeline, not the policy)
    train = [
        LEROBOT_TRAIN, "--dataset.repo_id=local/franka_kinesthetic", f"--dataset.root={data}",
        "--policy.type=seq2seq", "--policy.device=cpu", "--policy.push_to_hub=false",
        "--policy.dim_model=32", "--policy.dim_feedforward=64", "--policy.max_exploration_steps=16",
        "--policy.max_skill_steps=16", "--steps=4", "--batch_size=8", "--save_freq=4", "--log_freq=2",
        "--num_workers=0", f"--output_dir={tmp_path / 'train'}", "--trackio.enable=false",
    ]  # fmt: skip
    _run(train, tmp_path)
    return data, tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_rollout_on_franky_sim(franky_sim_server, trained, tmp_path):
    data, ckpt = trained
    # 3. deploy on franky-sim, homed to the demonstrations' start pose first (the policy would otherwise
    #    make its own approach to it at max_action_step per step, above the 0.25 m/s speed limit)
    home = read_episodes(data)[0].states[0, 6:9].astype(np.float64)  # (3,) base frame, m
    root = tmp_path / "rollout_franka"
    rollout = [
        LEROBOT_ROLLOUT, "--strategy.type=episodic", f"--policy.path={ckpt}", "--policy.device=cpu",
        "--robot.type=franka_seq2seq", f"--robot.robot_ip={franky_sim_server}", "--robot.realtime=ignore",
        f"--robot.home_position=[{home[0]},{home[1]},{home[2]}]",
        f"--robot.safety.max_linear_speed={LOOSE_SPEED}",
        "--fps=10", "--dataset.fps=10", "--dataset.repo_id=local/rollout_franka", f"--dataset.root={root}",
        "--dataset.num_episodes=1", f"--dataset.episode_time_s={EPISODE_S}", "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false", "--dataset.single_task=open the door",
    ]  # fmt: skip
    _run(rollout, tmp_path)

    ds = LeRobotDataset("local/rollout_franka", root=root)
    assert ds.num_episodes == 1 and ds.meta.robot_type == "franka_seq2seq"
    assert [schema_name(k) for k in ds.features[schema.OBS_STATE]["names"]] == list(schema.STATE_NAMES)
    assert [schema_name(k) for k in ds.features[schema.ACTION]["names"]] == list(schema.ACTION_NAMES)
    n = ds.num_frames
    assert 10 <= n <= 10 * EPISODE_S + 1, n
    states = torch.stack([ds[i][schema.OBS_STATE] for i in range(n)]).numpy()  # (n, 18)
    actions = torch.stack([ds[i][schema.ACTION] for i in range(n)])  # (n, 6)
    assert np.linalg.norm(states[0, 6:9] - home) < 0.01, "not homed"
    bank_actions, bank_lengths, _ = Seq2SeqPolicy.from_pretrained(ckpt).exploration_bank()
    T = int(bank_lengths.min())
    # The policy's own homing (Seq2SeqConfig.homing: to within 0.5 mm, at most max_homing_steps = 20) comes
    # first, then the exploration exactly as the bank holds it.
    starts = [
        k
        for k in range(0, 21)
        for row in range(len(bank_lengths))
        if k + T <= n and torch.allclose(bank_actions[row, :T], actions[k : k + T], atol=1e-6)
    ]
    assert starts, f"no bank exploration in the first {n} recorded actions: {actions[:4]}"
    k = starts[0]
    moved = states[k + T - 1, 7] - states[k, 7]  # the exploration goes along -y, ~4.8 cm
    assert moved < -0.02, f"moved {moved:.4f} m along y during the exploration"


@pytest.mark.slow
def test_deploy_command_records_each_episode(franky_sim_server, trained, tmp_path):
    """seq2seq-franka-deploy's loop on franky-sim: homing before each episode, the policy's exploration,
    plan and skill, then a stop on its own; the operator's verdict and the plan in deploy_info.json."""
    data, ckpt = trained
    home = read_episodes(data)[0].states[0, 6:9].astype(np.float64)
    cfg = DeployConfig(
        policy_path=ckpt,
        output_dir=tmp_path / "deploy",
        robot=FrankaSeq2SeqConfig(
            robot_ip=franky_sim_server,
            realtime="ignore",
            home_position=tuple(float(v) for v in home),
            safety=SafetyConfig(max_linear_speed=LOOSE_SPEED),
        ),
        episodes=2,
        max_seconds=8.0,
    )
    verdicts = iter([True, False])
    out = deploy(cfg, judge=lambda i: next(verdicts))
    saved = json.loads((cfg.output_dir / "deploy_info.json").read_text())
    assert saved["n_episodes"] == 2 and saved["successes"] == 1 and saved["robot"] == "franka_seq2seq"
    assert saved["summary"] == out["summary"] and 0.0 < saved["ci95_low"] < 0.5 < saved["ci95_high"] < 1.0
    for row in saved["episodes"]:
        assert row["stop_reason"] == "plan done", row["stop_reason"]
        assert 0 < row["plan_length"] == len(row["plan"]) and len(row["plan"][0]) == schema.ACTION_DIM
        assert row["homing_steps"] is not None and row["homing_steps"] <= 20
        assert row["planned_at_step"] > row["homing_steps"]
        assert len(row["wrench"]) == row["steps"] < 80 and len(row["wrench"][0]) == 6
        assert row["peak_contact_force"] == pytest.approx(0.0, abs=1e-6)  # franky-sim: no external wrench

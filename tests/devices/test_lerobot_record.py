"""`lerobot-record --robot.type=seq2seq_sim --teleop.type=seq2seq_expert`, end to end through LeRobot's own
entry point (plugin discovery included): two door demonstrations, converted with the shipped mapping into a
dataset that `seq2seq-dataset validate` accepts, whose episodes are the expert's (exploration then skill,
solved, frame for frame those of run_expert_episode for the robot's seeds), and that `lerobot-train
--policy.type=seq2seq` trains on."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dataset_tools import schema
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate
from lerobot_seq2seq.devices.seq2seq_sim import RAW_ACTION_NAMES, RAW_STATE_NAMES
from sim_envs.experts import run_expert_episode
from sim_envs.tasks import get_task

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
LEROBOT_RECORD = shutil.which("lerobot-record") or str(BIN / "lerobot-record")
LEROBOT_TRAIN = shutil.which("lerobot-train") or str(BIN / "lerobot-train")
SEQ2SEQ_DATASET = shutil.which("seq2seq-dataset") or str(BIN / "seq2seq-dataset")
ENV = {
    **os.environ,
    "HF_HUB_OFFLINE": "1",
    "OMP_NUM_THREADS": "1",
    "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
}
SEED = 5
EPISODES = 2
# An upper bound only: the expert ends each episode (about 7 s at 10 Hz); a loaded machine paces slower.
EPISODE_TIME_S = 60


def _run(cmd: list[str], cwd: Path, timeout: int) -> subprocess.CompletedProcess[str]:
    r = subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, " ".join(cmd) + "\n" + r.stdout[-2000:] + r.stderr[-3000:]
    return r


@pytest.mark.slow
def test_lerobot_record_with_the_scripted_expert_gives_a_trainable_seq2seq_dataset(tmp_path: Path) -> None:
    raw, out = tmp_path / "raw_door", tmp_path / "door"
    _run([
        LEROBOT_RECORD, "--robot.type=seq2seq_sim", "--robot.env.type=door_open", f"--robot.seed={SEED}",
        "--teleop.type=seq2seq_expert", "--dataset.repo_id=local/raw_door", f"--dataset.root={raw}",
        "--dataset.fps=10", f"--dataset.num_episodes={EPISODES}",
        f"--dataset.episode_time_s={EPISODE_TIME_S}",
        "--dataset.reset_time_s=0", "--dataset.video=false", "--dataset.push_to_hub=false",
        "--dataset.single_task=open the door", "--play_sounds=false",
    ], tmp_path, timeout=600)  # fmt: skip
    info = json.loads((raw / "meta" / "info.json").read_text())
    assert info["robot_type"] == schema.ROBOT_TYPE and info["fps"] == 10
    assert info["features"][schema.OBS_STATE]["names"] == list(RAW_STATE_NAMES)
    assert info["features"][schema.ACTION]["names"] == list(RAW_ACTION_NAMES)

    mapping = REPO / "configs" / "mappings" / "seq2seq_sim_door_open.json"
    _run([SEQ2SEQ_DATASET, "convert", "--input", str(raw), "--mapping", str(mapping), "--root", str(out)],
         tmp_path, timeout=300)  # fmt: skip
    report = validate(out)
    assert report.problems == [] and report.ok, report.table()
    assert [(e.n_exploration > 0, e.n_skill > 0, e.success) for e in report.episodes] == [
        (True, True, True)
    ] * 2

    env = get_task("door_open").make_env()
    for k, ep in enumerate(read_episodes(out)):
        phases = np.asarray(ep.phases).reshape(-1)
        first_skill = int(np.argmax(phases == schema.PHASE_SKILL))
        assert first_skill > 0 and (phases[:first_skill] == schema.PHASE_EXPLORATION).all()
        assert (phases[first_skill:] == schema.PHASE_SKILL).all(), phases  # exploration, then skill
        ref = run_expert_episode(env, SEED + k)  # the robot's k-th episode has seed SEED + k
        assert ep.success and ref.success
        np.testing.assert_array_equal(phases, ref.phases)
        np.testing.assert_allclose(
            ep.states, ref.states, atol=1e-5
        )  # the orientation goes through a quaternion
        np.testing.assert_array_equal(ep.actions, ref.actions)
        assert ep.hidden_state is not None
        np.testing.assert_array_equal(ep.hidden_state, ref.hidden_state)

    train = tmp_path / "train"
    _run([
        LEROBOT_TRAIN, "--dataset.repo_id=local/door", f"--dataset.root={out}", "--policy.type=seq2seq",
        "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.dim_model=64",
        "--policy.dim_feedforward=128", "--steps=5", "--batch_size=4", "--save_freq=5", "--log_freq=1",
        "--num_workers=0", f"--output_dir={train}", "--trackio.enable=false",
    ], tmp_path, timeout=600)  # fmt: skip
    assert (train / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()

"""`lerobot-train --policy.type=seq2seq|bc_lstm` runs unchanged and writes a loadable checkpoint; the bank
honours --dataset.episodes, with one process and under `accelerate launch` with two; LeRobot 0.7's Trackio
tracker records our training metrics offline."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from dataset_tools import schema
from lerobot_seq2seq.modeling_bc_lstm import BCLSTMPolicy
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from tests.policy.conftest import M_MAX, T_MAX, build, small_config

BIN = Path(sys.executable).parent
LEROBOT_TRAIN = shutil.which("lerobot-train") or str(BIN / "lerobot-train")
ACCELERATE = shutil.which("accelerate") or str(BIN / "accelerate")
TRACKIO = shutil.which("trackio") or str(BIN / "trackio")
SEQ2SEQ = [f"--policy.max_exploration_steps={T_MAX}", f"--policy.max_skill_steps={M_MAX}"]
TRAINED_EPISODES = [1, 3, 5, 6]  # --dataset.episodes


def _train(
    root: Path,
    out: Path,
    policy_type: str,
    args: list[str],
    launcher: list[str] | None = None,
    env_extra: dict[str, str] | None = None,
) -> Path:
    tracking = [] if any(a.startswith("--trackio.") for a in args) else ["--trackio.enable=false"]
    cmd = [
        *(launcher or []), LEROBOT_TRAIN, "--dataset.repo_id=local/synthetic", f"--dataset.root={root}",
        f"--policy.type={policy_type}", "--policy.device=cpu", "--policy.push_to_hub=false", *args,
        "--log_freq=2", "--num_workers=0", f"--output_dir={out}", *tracking,
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", **(env_extra or {})}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def _bank_episodes(policy: Seq2SeqPolicy, root: Path) -> list[int]:
    """Which dataset episodes the bank rows are (the explorations of `distinct_root` all differ)."""
    reference, _, _ = build(small_config(), root)
    return [
        next(i for i in range(len(reference.bank_actions)) if torch.equal(row, reference.bank_actions[i]))
        for row in policy.bank_actions
    ]


@pytest.mark.parametrize(
    ("policy_type", "extra", "cls"),
    [
        ("seq2seq", [*SEQ2SEQ, "--policy.oracle_weight=1.0"], Seq2SeqPolicy),
        ("bc_lstm", ["--policy.history=16"], BCLSTMPolicy),
    ],
)
@pytest.mark.slow
def test_lerobot_train_writes_a_checkpoint_from_pretrained_loads(
    tmp_path, distinct_root, policy_type, extra, cls
):
    episodes = "[" + ",".join(map(str, TRAINED_EPISODES)) + "]"
    steps = ["--steps=8", "--batch_size=8", "--save_freq=8", f"--dataset.episodes={episodes}"]
    ckpt = _train(distinct_root, tmp_path / "train", policy_type, [*extra, *steps])
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (ckpt / name).is_file(), name
    policy = cls.from_pretrained(ckpt)
    assert isinstance(policy, cls)
    action = policy.select_action({schema.OBS_STATE: torch.zeros(2, schema.STATE_DIM)})
    assert action.shape == (2, schema.ACTION_DIM) and torch.isfinite(action).all()
    if policy_type == "seq2seq":  # the bank travelled with the checkpoint: the trained episodes only
        # 64 frames drawn from 4 episodes of 16: each is missed with probability (3/4)^64 ~ 1e-8
        assert _bank_episodes(policy, distinct_root) == TRAINED_EPISODES


@pytest.mark.slow
def test_accelerate_launch_two_processes_keeps_every_trained_episode(tmp_path, distinct_root):
    """Two CPU processes (gloo). accelerate's `--cpu` launches one process without MPI; `--multi_gpu` with
    --policy.device=cpu runs torch's launcher on the CPU."""
    launcher = [
        ACCELERATE, "launch", "--multi_gpu", "--num_processes", "2", "--num_machines", "1",
        "--mixed_precision", "no", "--dynamo_backend", "no", "--main_process_port", "29517",
    ]  # fmt: skip
    episodes = "[" + ",".join(map(str, TRAINED_EPISODES)) + "]"
    args = [*SEQ2SEQ, "--steps=8", "--batch_size=4", "--save_freq=8", f"--dataset.episodes={episodes}"]
    ckpt = _train(distinct_root, tmp_path / "train", "seq2seq", args, launcher)
    policy = Seq2SeqPolicy.from_pretrained(ckpt)
    # 2 x 8 x 4 = 64 frames over both processes (32 each) from 4 episodes: see the test above
    assert _bank_episodes(policy, distinct_root) == TRAINED_EPISODES


@pytest.mark.slow
def test_trackio_records_our_training_metrics_offline(tmp_path, distinct_root):
    """`--trackio.enable=true --trackio.push_to_hub=false` (Trackio replaced wandb in LeRobot 0.7): every
    metric our forward returns (nll, the skill-length loss, the oracle's latent_mse) is stored at every
    logged step in a local project, read back through Trackio's own CLI."""
    tracking = {"TRACKIO_DIR": str(tmp_path / "trackio")}
    args = [
        *SEQ2SEQ, "--policy.oracle_weight=1.0", "--steps=4", "--batch_size=4", "--save_freq=4",
        "--trackio.enable=true", "--trackio.push_to_hub=false", "--trackio.project=seq2seq_test",
    ]  # fmt: skip
    _train(distinct_root, tmp_path / "train", "seq2seq", args, env_extra=tracking)

    def get(*query: str) -> dict:
        env = {**os.environ, "HF_HUB_OFFLINE": "1", **tracking}
        res = subprocess.run(
            [TRACKIO, "get", *query, "--json"], capture_output=True, text=True, env=env, timeout=120
        )
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
        return json.loads(res.stdout)

    [run] = get("project", "--project", "seq2seq_test")["runs"]
    for metric in ("train/nll", "train/length", "train/latent_mse"):
        values = get("metric", "--project", "seq2seq_test", "--run", run["name"], "--metric", metric)[
            "values"
        ]
        assert [v["step"] for v in values] == [2, 4], (metric, values)
        assert all(math.isfinite(v["value"]) for v in values), (metric, values)

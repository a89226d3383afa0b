"""`lerobot-train --policy.type=seq2seq|bc_lstm` runs unchanged and writes a loadable checkpoint."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import torch

from dataset_tools import schema
from lerobot_seq2seq.modeling_bc_lstm import BCLSTMPolicy
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from tests.policy.conftest import M_MAX, T_MAX

LEROBOT_TRAIN = shutil.which("lerobot-train") or str(Path(os.sys.executable).parent / "lerobot-train")


@pytest.mark.parametrize(
    ("policy_type", "extra", "cls"),
    [
        ("seq2seq", [f"--policy.max_exploration_steps={T_MAX}", f"--policy.max_skill_steps={M_MAX}",
                     "--policy.oracle_weight=1.0"], Seq2SeqPolicy),
        ("bc_lstm", ["--policy.history=16"], BCLSTMPolicy),
    ],
)  # fmt: skip
def test_lerobot_train_writes_a_checkpoint_from_pretrained_loads(
    tmp_path, synthetic_root, policy_type, extra, cls
):
    out = tmp_path / "train"
    cmd = [
        LEROBOT_TRAIN, "--dataset.repo_id=local/synthetic", f"--dataset.root={synthetic_root}",
        f"--policy.type={policy_type}", "--policy.device=cpu", "--policy.push_to_hub=false", *extra,
        "--steps=4", "--batch_size=4", "--save_freq=4", "--log_freq=2", "--num_workers=0",
        f"--output_dir={out}", "--wandb.enable=false",
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    ckpt = out / "checkpoints" / "000004" / "pretrained_model"
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (ckpt / name).is_file(), name
    policy = cls.from_pretrained(ckpt)
    assert isinstance(policy, cls)
    action = policy.select_action({schema.OBS_STATE: torch.zeros(2, schema.STATE_DIM)})
    assert action.shape == (2, schema.ACTION_DIM) and torch.isfinite(action).all()
    if policy_type == "seq2seq":
        assert policy.config.exploration_bank_size == 24  # the bank travelled with the checkpoint
        assert float(policy.bank_actions.abs().sum()) > 0

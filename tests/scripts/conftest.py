"""Fixtures of the command tests: a small recorded door dataset and a Seq2Seq checkpoint made from it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from lerobot.configs.policies import PreTrainedConfig


def save_processors(cfg: PreTrainedConfig, out: Path, stats: Any = None) -> None:
    """The checkpoint's processors: the policy's own with dataset statistics, else plain (no normaliser)."""
    from lerobot.policies.factory import make_pre_post_processors

    pre, post = make_pre_post_processors(cfg, dataset_stats=stats) if stats is not None else _plain(cfg)
    pre.save_pretrained(out)
    post.save_pretrained(out)


def _plain(cfg: PreTrainedConfig) -> Any:
    from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

    s = make_default_policy_processor_steps(cfg, None)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, s.to_device], output_steps=[s.to_cpu]
    )


@pytest.fixture(scope="module")
def recorded_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from dataset_tools.record import record

    return record("door_open", 3, tmp_path_factory.mktemp("data") / "door_open", seed=0, progress=False)


@pytest.fixture(scope="module")
def seq2seq_ckpt(tmp_path_factory: pytest.TempPathFactory, recorded_root: Path) -> Path:
    """A small untrained Seq2Seq checkpoint built the LeRobot way from 3 expert demos (as lerobot-train
    would save it, with a train_config.json naming its dataset)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from lerobot_seq2seq import Seq2SeqConfig

    cfg = Seq2SeqConfig(device="cpu", dim_model=32, dim_feedforward=64, dropout=0.0)
    meta = LeRobotDatasetMetadata("local/door_open", root=recorded_root)
    policy = make_policy(cfg, ds_meta=meta)
    out = tmp_path_factory.mktemp("s2s") / "pretrained_model"
    policy.save_pretrained(out)
    save_processors(cfg, out, meta.stats)
    (out / "train_config.json").write_text(
        json.dumps({"dataset": {"repo_id": "local/door_open", "root": str(recorded_root)}})
    )
    return out

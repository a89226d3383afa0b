"""Fixtures for the policy tests: a small synthetic LeRobot dataset and policies built the LeRobot way."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from dataset_tools import schema
from lerobot_seq2seq import Seq2SeqConfig
from tests.policy.synthetic import make_episodes, write_dataset

T_MAX, M_MAX = 8, 12  # synthetic episodes have T = 6, M = 10


@pytest.fixture(scope="session")
def synthetic_episodes() -> list[dict]:
    return make_episodes(24, seed=0)


@pytest.fixture(scope="session")
def synthetic_root(tmp_path_factory: pytest.TempPathFactory, synthetic_episodes: list[dict]) -> Path:
    root = tmp_path_factory.mktemp("data") / "synthetic"
    write_dataset(root, synthetic_episodes)
    return root


@pytest.fixture(scope="session")
def distinct_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """24 synthetic episodes whose explorations all differ (to tell bank entries apart)."""
    root = tmp_path_factory.mktemp("data") / "distinct"
    write_dataset(root, make_episodes(24, seed=0, distinct_probes=True))
    return root


def small_config(**overrides) -> Seq2SeqConfig:
    kwargs = dict(
        device="cpu", max_exploration_steps=T_MAX, max_skill_steps=M_MAX, dim_model=64, dim_feedforward=128,
        dropout=0.0,
    )  # fmt: skip
    kwargs.update(overrides)
    return Seq2SeqConfig(**kwargs)


def build(cfg, root: Path):
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    return policy, pre, post


def training_dataset(cfg, root: Path, episodes: list[int] | None = None) -> LeRobotDataset:
    """The dataset as lerobot-train reads it for `cfg`: single frames, or windows where the policy asks."""
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    if cfg.observation_delta_indices is None:
        return LeRobotDataset("local/synthetic", root=root, episodes=episodes)
    keys = [k for k in meta.features if k.startswith("observation.")]
    delta = {k: [i / meta.fps for i in cfg.observation_delta_indices] for k in keys}
    delta[schema.ACTION] = [i / meta.fps for i in cfg.action_delta_indices]
    return LeRobotDataset("local/synthetic", root=root, delta_timestamps=delta, episodes=episodes)


def batch_of(ds: LeRobotDataset, indices: list[int]) -> dict[str, torch.Tensor]:
    items = [ds[i] for i in indices]
    return {
        k: torch.stack([it[k] for it in items]) for k in items[0] if isinstance(items[0][k], torch.Tensor)
    }


def fit(policy, batch: dict[str, torch.Tensor], steps: int) -> None:
    """`steps` full-batch AdamW steps on `batch` (clipped as lerobot-train does), then eval mode."""
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    policy.train()
    for _ in range(steps):
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        opt.step()
    policy.eval()

"""Fixtures for the dataset tools: synthetic episodes, a fake sim env and expert, offline Hub."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def make_episode(
    rng: np.random.Generator,
    T: int = 12,
    k: int = 4,
    seed: int = 0,
    hidden: bool = True,
    success: bool = True,
) -> dict:
    states = rng.normal(size=(T, 18))
    states[:, 9:12] *= 0.05  # orientations near R_ref, as a real task's (validate checks their continuity)
    return {
        "states": states.astype(np.float32),
        "actions": rng.normal(scale=0.01, size=(T, 6)).astype(np.float32),
        "phases": (np.arange(T) >= k).astype(np.float32),
        "hidden_state": rng.uniform(-0.1, 0.1, size=3).astype(np.float32) if hidden else None,
        "success": success,
        "seed": seed,
    }


@pytest.fixture
def episodes() -> list[dict]:
    rng = np.random.default_rng(0)
    return [make_episode(rng, T=10 + 3 * i, k=3 + i, seed=i) for i in range(4)]


@dataclass
class FakeRecord:
    states: np.ndarray
    actions: np.ndarray
    phases: np.ndarray
    hidden_state: np.ndarray
    success: bool
    seed: int


class FakeEnv:
    """Stands in for the MuJoCo env: deterministic per seed, renders a tiny image."""

    def __init__(self) -> None:
        self.t = 0

    def reset(self, seed: int | None = None):
        self.t = 0
        return np.zeros(18, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(18, np.float32), 0.0, False, False, {}

    def render(self):
        return np.full((64, 64, 3), (10 * self.t) % 255, dtype=np.uint8)


def fake_expert(fail_seeds: set[int] | None = None, interrupt_at: int | None = None):
    """run_expert_episode stand-in; raises KeyboardInterrupt on the call with seed `interrupt_at`."""
    calls: list[int] = []

    def run(env, seed, exploration=None, skill=None):
        calls.append(seed)
        if interrupt_at is not None and seed == interrupt_at:
            raise KeyboardInterrupt
        rng = np.random.default_rng(seed)
        ep = make_episode(rng, T=8 + seed % 3, k=3, seed=seed)
        env.reset(seed=seed)
        for _ in range(len(ep["states"]) - 1):
            env.step(np.zeros(6))
        return FakeRecord(
            ep["states"],
            ep["actions"],
            ep["phases"],
            ep["hidden_state"],
            seed not in (fail_seeds or set()),
            seed,
        )

    run.calls = calls  # type: ignore[attr-defined]
    return run


def window_dataset(root, repo_id: str = "local/test"):
    """The policy's training windows: every sample covers its whole episode (L = max episode length)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from dataset_tools import schema

    meta_ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    lengths = [int(e["length"]) for e in meta_ds.meta.episodes]
    L = max(lengths)
    fps = meta_ds.fps
    keys = (schema.OBS_STATE, schema.ACTION, schema.PHASE)
    dt = {k: [i / fps for i in range(-(L - 1), L)] for k in keys}
    return LeRobotDataset(repo_id, root=root, delta_timestamps=dt, video_backend="pyav"), L, lengths

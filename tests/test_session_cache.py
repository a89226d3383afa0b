"""The suite keeps the Arrow copies LeRobot's dataset loading writes out of the user's cache."""

from __future__ import annotations

from pathlib import Path

import datasets.config
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from tests.conftest import SESSION_DATASETS_CACHE
from tests.policy.synthetic import make_episodes, write_dataset


def test_loading_a_dataset_writes_its_arrow_copy_into_the_sessions_cache(tmp_path: Path) -> None:
    assert Path(datasets.config.HF_DATASETS_CACHE) == SESSION_DATASETS_CACHE
    before = {p for p in SESSION_DATASETS_CACHE.rglob("*.arrow")}
    root = tmp_path / "cache_probe"
    write_dataset(root, make_episodes(2, seed=7))
    ds = LeRobotDataset("local/cache_probe", root=root)
    assert len(ds) > 0
    written = {p for p in SESSION_DATASETS_CACHE.rglob("*.arrow")} - before
    assert written, "loading a dataset wrote no Arrow copy into the session's cache"

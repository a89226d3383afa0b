from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from dataset_tools import schema
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import load_frames, read_episodes
from dataset_tools.writer import TargetExistsError, write_episodes

from .conftest import window_dataset


def _siblings(path):
    return sorted(p.name for p in path.parent.iterdir())


def test_write_roundtrip_through_lerobot(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes, repo_id="local/test")
    ds = LeRobotDataset("local/test", root=root, video_backend="pyav")
    assert ds.num_episodes == len(episodes)
    assert len(ds) == sum(len(e["states"]) for e in episodes)
    assert tuple(ds.meta.info["features"][schema.OBS_STATE]["shape"]) == (18,)
    i = 0
    for ep_idx, e in enumerate(episodes):
        for t in range(len(e["states"])):
            item = ds[i]
            assert int(item["episode_index"]) == ep_idx and int(item["frame_index"]) == t
            np.testing.assert_array_equal(item[schema.OBS_STATE].numpy(), e["states"][t])
            np.testing.assert_array_equal(item[schema.ACTION].numpy(), e["actions"][t])
            assert float(item[schema.PHASE]) == e["phases"][t]
            np.testing.assert_array_equal(item[schema.HIDDEN_STATE].numpy(), e["hidden_state"])
            assert item["task"] == schema.DEFAULT_TASK
            i += 1
    side = schema.read_episode_sidecar(root)
    assert [r["n_exploration"] for r in side] == [3, 4, 5, 6]
    assert [r["seed"] for r in side] == [0, 1, 2, 3]
    assert _siblings(root) == ["ds"]  # no temporary folder left beside it
    back = read_episodes(root)
    np.testing.assert_array_equal(back[2].states, episodes[2]["states"])


def test_fast_path_equals_add_frame_loop(tmp_path, episodes):
    fast = write_episodes(tmp_path / "fast", episodes, repo_id="local/fast")
    slow = LeRobotDataset.create(
        "local/slow",
        10,
        schema.features(True),
        root=tmp_path / "slow",
        use_videos=False,
        robot_type=schema.ROBOT_TYPE,
    )
    for e in episodes:
        ctx = schema.episode_context(e["states"], e["actions"], e["phases"])
        for t in range(len(e["states"])):
            slow.add_frame(
                {
                    schema.OBS_STATE: e["states"][t],
                    schema.ACTION: e["actions"][t],
                    schema.PHASE: e["phases"][t : t + 1],
                    schema.HIDDEN_STATE: e["hidden_state"],
                    schema.CONTEXT: ctx,
                    "task": schema.DEFAULT_TASK,
                }
            )
        slow.save_episode()
    slow.finalize()
    a = LeRobotDataset("local/fast", root=fast, video_backend="pyav")
    b = LeRobotDataset("local/slow", root=tmp_path / "slow", video_backend="pyav")
    assert a.hf_dataset.features == b.hf_dataset.features
    fa, fb = load_frames(fast), load_frames(tmp_path / "slow")
    assert list(fa.columns) == list(fb.columns)
    for k in fa.columns:
        np.testing.assert_array_equal(np.stack(fa[k].to_numpy()), np.stack(fb[k].to_numpy()), err_msg=k)
    assert set(a.meta.stats) == set(b.meta.stats)
    for key in a.meta.stats:
        assert set(a.meta.stats[key]) == set(b.meta.stats[key])
        for stat in a.meta.stats[key]:
            # the context's are in closed form (constant within an episode), LeRobot's from histograms
            # with 1e-10 bin padding and float32 sums, so its std and padding-row quantiles differ by ~1e-6
            atol = 1e-5 if key == schema.CONTEXT else 0.0
            np.testing.assert_allclose(
                a.meta.stats[key][stat],
                b.meta.stats[key][stat],
                rtol=1e-6,
                atol=atol,
                err_msg=f"{key} {stat}",
            )
    info_a = json.loads((fast / "meta" / "info.json").read_text())
    info_b = json.loads((tmp_path / "slow" / "meta" / "info.json").read_text())
    assert info_a == info_b
    ea = pd.read_parquet(fast / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    eb = pd.read_parquet(tmp_path / "slow" / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert list(ea.columns) == list(eb.columns)
    for col in ("episode_index", "length", "dataset_from_index", "dataset_to_index", "data/file_index"):
        np.testing.assert_array_equal(ea[col].to_numpy(), eb[col].to_numpy())


def test_training_windows_load(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes, repo_id="local/test")
    ds, L, lengths = window_dataset(root)
    W = 2 * L - 1
    item = ds[0]  # first frame of episode 0
    assert item[schema.OBS_STATE].shape == (W, 18)
    assert item[schema.ACTION].shape == (W, 6)
    assert item[schema.PHASE].shape == (W,)
    pad = item[f"{schema.OBS_STATE}_is_pad"]
    assert pad.shape == (W,)
    # frame 0 sits at window position L-1: everything before is padding, then the episode, then padding
    assert (
        pad[: L - 1].all() and not pad[L - 1 : L - 1 + lengths[0]].any() and pad[L - 1 + lengths[0] :].all()
    )
    np.testing.assert_array_equal(item[schema.OBS_STATE][L - 1].numpy(), episodes[0]["states"][0])
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False)
    batch = next(iter(loader))
    assert batch[schema.ACTION].shape == (4, W, 6)


def test_existing_target_refused_then_overwritten(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes[:1])
    with pytest.raises(TargetExistsError, match=re.escape("already exists; pass --overwrite")):
        write_episodes(root, episodes)
    assert LeRobotDataset("local/x", root=root, video_backend="pyav").num_episodes == 1
    write_episodes(root, episodes, overwrite=True)
    assert LeRobotDataset("local/x", root=root, video_backend="pyav").num_episodes == len(episodes)
    assert _siblings(root) == ["ds"]


def test_invalid_episodes_write_nothing(tmp_path, episodes):
    episodes[1]["states"][2, 4] = np.nan
    episodes[2]["phases"][:] = 1.0
    episodes[3]["hidden_state"] = None
    with pytest.raises(DatasetInputError) as ei:
        write_episodes(tmp_path / "ds", episodes)
    msg = str(ei.value)
    assert "episode 1, row 2, field 'observation.state': nan in 'ty', expected a finite number" in msg
    assert "episode 2, row 0, field 'observation.phase': episode starts in the skill phase" in msg
    assert "hidden-state labels present in some episodes but absent in episode(s) 3" in msg
    assert list(tmp_path.iterdir()) == []


def test_interrupted_write_leaves_nothing(tmp_path, episodes, monkeypatch):
    from dataset_tools import writer

    calls = {"n": 0}
    orig = writer.EpisodeWriter.add

    def add(self, ep, frames=None):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return orig(self, ep, frames)

    monkeypatch.setattr(writer.EpisodeWriter, "add", add)
    with pytest.raises(KeyboardInterrupt):
        write_episodes(tmp_path / "ds", episodes)
    assert list(tmp_path.iterdir()) == []


def test_without_hidden_state(tmp_path, episodes):
    for e in episodes:
        e["hidden_state"] = None
    root = write_episodes(tmp_path / "ds", episodes)
    ds = LeRobotDataset("local/x", root=root, video_backend="pyav")
    assert schema.HIDDEN_STATE not in ds.features
    assert all(r["hidden_state"] is None for r in schema.read_episode_sidecar(root))

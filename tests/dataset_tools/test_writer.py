from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from dataset_tools import schema
from dataset_tools.episode import as_episode
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import load_frames, read_episodes
from dataset_tools.writer import TargetExistsError, write_episodes

from .conftest import make_episode, window_dataset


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


def _add_frame_loop(root, episodes, repo_id="local/slow"):
    """The same episodes the plain LeRobot way: one add_frame per step, save_episode, finalize."""
    ds = LeRobotDataset.create(
        repo_id, 10, schema.features(True), root=root, use_videos=False, robot_type=schema.ROBOT_TYPE
    )
    for e in episodes:
        for t in range(len(e["states"])):
            ds.add_frame(
                {
                    schema.OBS_STATE: e["states"][t],
                    schema.ACTION: e["actions"][t],
                    schema.PHASE: e["phases"][t : t + 1],
                    schema.HIDDEN_STATE: e["hidden_state"],
                    "task": schema.DEFAULT_TASK,
                }
            )
        ds.save_episode()
    ds.finalize()
    return root


@pytest.mark.slow
def test_writer_equals_add_frame_loop(tmp_path, episodes):
    """Whole episodes through save_episode(episode_data=...) give LeRobot's own files: data, info.json,
    statistics and episode metadata equal to an add_frame loop's."""
    fast = write_episodes(tmp_path / "fast", episodes, repo_id="local/fast")
    slow = _add_frame_loop(tmp_path / "slow", episodes)
    a = LeRobotDataset("local/fast", root=fast, video_backend="pyav")
    b = LeRobotDataset("local/slow", root=slow, video_backend="pyav")
    assert a.hf_dataset.features == b.hf_dataset.features
    fa, fb = load_frames(fast), load_frames(slow)
    assert list(fa.columns) == list(fb.columns)
    for k in fa.columns:
        np.testing.assert_array_equal(np.stack(fa[k].to_numpy()), np.stack(fb[k].to_numpy()), err_msg=k)
    assert set(a.meta.stats) == set(b.meta.stats)
    for key in a.meta.stats:
        assert set(a.meta.stats[key]) == set(b.meta.stats[key])
        for stat in a.meta.stats[key]:
            np.testing.assert_array_equal(
                a.meta.stats[key][stat], b.meta.stats[key][stat], err_msg=f"{key} {stat}"
            )
    info_a = json.loads((fast / "meta" / "info.json").read_text())
    info_b = json.loads((slow / "meta" / "info.json").read_text())
    assert info_a == info_b
    ea = pd.read_parquet(fast / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    eb = pd.read_parquet(slow / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert list(ea.columns) == list(eb.columns)
    for col in ea.columns:
        np.testing.assert_array_equal(np.stack(ea[col].to_numpy()), np.stack(eb[col].to_numpy()), err_msg=col)


def test_no_function_of_another_package_is_replaced_while_writing(tmp_path, episodes):
    """Checked from inside a write: the episodes come from a generator that looks at lerobot's and
    datasets' functions each time the writer asks for the next episode."""
    import inspect

    import datasets.arrow_dataset as arrow_dataset
    import lerobot.datasets.compute_stats as compute_stats
    import lerobot.datasets.dataset_metadata as dataset_metadata
    import lerobot.datasets.dataset_writer as dataset_writer

    watched = {
        "embed_images": (dataset_writer, "embed_images"),
        "compute_episode_stats": (dataset_writer, "compute_episode_stats"),
        "get_feature_stats": (compute_stats, "get_feature_stats"),
        "Dataset.from_dict": (arrow_dataset.Dataset, "from_dict"),
        "generate_fingerprint": (arrow_dataset, "generate_fingerprint"),
        "write_info": (dataset_metadata, "write_info"),
        "write_stats": (dataset_metadata, "write_stats"),
        "LeRobotDatasetMetadata.get_task_index": (dataset_metadata.LeRobotDatasetMetadata, "get_task_index"),
    }
    before = {name: inspect.getattr_static(owner, attr) for name, (owner, attr) in watched.items()}
    looks = []

    def feed():
        for e in episodes:
            yield e
            looks.append(
                {name: inspect.getattr_static(owner, attr) for name, (owner, attr) in watched.items()}
            )

    write_episodes(tmp_path / "ds", feed())
    assert len(looks) == len(episodes)  # the last look is after the last save_episode
    for look in looks:
        for name, fn in look.items():
            assert fn is before[name], name


@pytest.mark.slow
def test_episodes_stream_through_the_writer(tmp_path):
    """`write_episodes` holds one episode at a time: when episode k is asked for, episode k - 2 (handed to
    LeRobot and written) is no longer referenced anywhere."""
    import gc
    import weakref

    rng = np.random.default_rng(1)
    refs = []

    def feed():
        for k in range(6):
            if k >= 2:
                gc.collect()
                assert refs[k - 2]() is None, f"episode {k - 2} still held while episode {k} is written"
            ep = as_episode(make_episode(rng, T=12, k=4, seed=k))
            refs.append(weakref.ref(ep))
            yield ep

    root = write_episodes(tmp_path / "ds", feed())
    assert LeRobotDataset("local/x", root=root, video_backend="pyav").num_episodes == 6


def test_writes_no_episode_copy(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes)
    assert schema.CONTEXT not in json.loads((root / "meta" / "info.json").read_text())["features"]


def test_disk_size_is_the_add_frame_loops(tmp_path, episodes):
    fast = write_episodes(tmp_path / "fast", episodes)
    slow = _add_frame_loop(tmp_path / "slow", episodes)

    def size(root, sidecars=True):
        return sum(
            f.stat().st_size
            for f in root.rglob("*")
            if f.is_file() and (sidecars or not f.name.startswith("seq2seq_"))
        )

    assert size(fast, sidecars=False) == size(slow)  # LeRobot's own files, byte for byte in size
    assert size(fast) <= 1.2 * size(slow)  # with our two sidecars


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


def test_interrupted_write_leaves_nothing(tmp_path, episodes):
    def feed():
        yield from episodes[:2]
        raise KeyboardInterrupt  # Ctrl-C while the third episode is being made

    with pytest.raises(KeyboardInterrupt):
        write_episodes(tmp_path / "ds", feed())
    assert list(tmp_path.iterdir()) == []


def test_without_hidden_state(tmp_path, episodes):
    for e in episodes:
        e["hidden_state"] = None
    root = write_episodes(tmp_path / "ds", episodes)
    ds = LeRobotDataset("local/x", root=root, video_backend="pyav")
    assert schema.HIDDEN_STATE not in ds.features
    assert all(r["hidden_state"] is None for r in schema.read_episode_sidecar(root))

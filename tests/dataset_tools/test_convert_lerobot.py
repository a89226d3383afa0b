"""An existing LeRobot v3 dataset (made here with LeRobot's own `add_frame` loop) as input of `convert`."""

from __future__ import annotations

import numpy as np
import pytest

from dataset_tools.convert import convert
from dataset_tools.reader import read_episodes
from dataset_tools.rotations import quat_mul, rotvec_to_quat
from dataset_tools.validate import validate

from .test_convert import write_mapping

Q_REF = rotvec_to_quat(np.array([[np.pi, 0.0, 0.0]]))[0]
LENGTHS = (16, 22)
BOUNDARY = (6, 10)  # first skill frame of each episode at 20 Hz


def _make_source(root) -> list[dict]:
    """A 20 Hz dataset with another layout: state = wrench 6 | position 3 | quaternion 4 | velocity 6 |
    gripper 1, action = displacement 6 | gripper 1, and a `phase_flag` column."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    feats = {
        "observation.state": {"dtype": "float32", "shape": (20,), "names": None},
        "action": {"dtype": "float32", "shape": (7,), "names": None},
        "phase_flag": {"dtype": "float32", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create("local/other", 20, feats, root=root, use_videos=False)
    truth = []
    rng = np.random.default_rng(0)
    for T, k in zip(LENGTHS, BOUNDARY, strict=True):
        rot = rng.normal(scale=0.1, size=(T, 3))
        q = quat_mul(Q_REF[None], rotvec_to_quat(rot))
        state = np.concatenate(
            [rng.normal(size=(T, 6)), rng.normal(size=(T, 3)), q, rng.normal(size=(T, 6)), np.ones((T, 1))], 1
        ).astype(np.float32)
        action = np.concatenate([rng.normal(scale=0.01, size=(T, 6)), np.zeros((T, 1))], 1).astype(np.float32)
        phase = (np.arange(T) >= k).astype(np.float32)
        for t in range(T):
            ds.add_frame({"observation.state": state[t], "action": action[t], "phase_flag": phase[t : t + 1],
                          "task": "open the door"})  # fmt: skip
        ds.save_episode()
        expected = np.concatenate([state[:, :9], rot, state[:, 13:19]], 1)
        truth.append({"states": expected, "actions": action[:, :6], "phases": phase})
    ds.finalize()
    return truth


MAPPING = {
    "format": "lerobot",
    "wrench": "observation.state[0:6]",
    "position": "observation.state[6:9]",
    "orientation": {"quaternion": "observation.state[9:13]"},
    "reference_quaternion": [float(v) for v in Q_REF],
    "velocity": "observation.state[13:19]",
    "action": "action[0:6]",
    "boundary": {"phase_column": "phase_flag"},
}


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("src") / "other"
    return root, _make_source(root)


@pytest.mark.slow
def test_at_its_own_rate_the_columns_are_copied(tmp_path, source):
    root, truth = source
    convert([root], write_mapping(tmp_path, MAPPING), tmp_path / "out")
    assert validate(tmp_path / "out").ok
    eps = read_episodes(tmp_path / "out")
    import json

    assert json.loads((tmp_path / "out" / "meta" / "info.json").read_text())["fps"] == 20
    for ep, tr in zip(eps, truth, strict=True):
        np.testing.assert_allclose(ep.states, tr["states"], atol=1e-6)
        np.testing.assert_array_equal(ep.actions, tr["actions"])
        np.testing.assert_array_equal(ep.phases, tr["phases"])


def test_resampled_to_10hz_with_a_per_episode_index(tmp_path, source):
    root, truth = source
    m = {**MAPPING, "fps": 10, "boundary": {"index": {0: 3, 1: 5}}}
    convert([root], write_mapping(tmp_path, m), tmp_path / "out")
    eps = read_episodes(tmp_path / "out")
    for ep, tr, T in zip(eps, truth, LENGTHS, strict=True):
        K = (T - 1) // 2 + 1
        assert len(ep) == K
        np.testing.assert_allclose(
            ep.states[:, 6:9], tr["states"][::2, 6:9], atol=1e-6
        )  # ticks on even frames
        a = tr["actions"].astype(np.float64)
        binned = np.concatenate([a[:1], a[1 : 2 * K - 1].reshape(K - 1, 2, 6).sum(1)])  # (t_{k-1}, t_k]
        np.testing.assert_allclose(ep.actions, binned, atol=1e-6)
    assert [e.n_exploration for e in eps] == [3, 5]

"""The wrench's frame: read from a bag's header (or declared), expressed in the base frame through tf or the
EE orientation, recorded in the sidecar; a frame that cannot be transformed is refused (issue 27, point 3)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dataset_tools.convert import convert
from dataset_tools.convert.bags import TopicData, write_bag
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes
from dataset_tools.rotations import quat_conj, quat_mul, rotvec_to_quat

from . import multirate as mr
from .test_convert import write_mapping
from .test_convert_streams import check_against_truth


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz, (N, 3) -> (N, 3): q v conj(q)."""
    pure = np.concatenate([np.zeros((len(v), 1)), v], 1)  # (N, 4)
    return quat_mul(quat_mul(q, pure), quat_conj(q))[:, 1:]


def _in_sensor_frame(rec: mr.Recording) -> np.ndarray:
    """The recording's world-frame wrench in the frame of a sensor aligned with the tool: R^T w."""
    q = mr.world_quat(rec.wrench_t - rec.t0)  # (N, 4) the tool's orientation at the wrench's times
    w = rec.wrench
    return np.concatenate([_rotate(quat_conj(q), w[:, :3]), _rotate(quat_conj(q), w[:, 3:])], 1)  # (N, 6)


def _sidecar(root) -> dict:
    return json.loads((root / "meta" / "seq2seq_episodes.jsonl").read_text().splitlines()[0])


@pytest.mark.parametrize("tf_topic", ["/tf", "/tf_static"])
@pytest.mark.slow
def test_a_bag_wrench_in_the_sensor_frame_is_rotated_into_the_base_through_tf(tmp_path, tf_topic):
    rec = mr.recording(seed=2, duration=3.0)
    topics = mr.bag_topics(rec)
    topics["/ft"] = TopicData("wrench", rec.wrench_t, _in_sensor_frame(rec), frames=("link_ft", "-"))
    pose = np.concatenate([rec.pos, rec.quat], 1)  # the sensor moves with the tool: world -> link_ft
    topics[tf_topic] = TopicData("tf", rec.pose_t, pose, frames=("world", "link_ft"))
    write_bag(tmp_path / "bag", topics)
    convert([tmp_path / "bag"], write_mapping(tmp_path, mr.bag_mapping()), tmp_path / "out")
    (ep,) = read_episodes(tmp_path / "out")  # was: stored in link_ft as if it were the world frame
    check_against_truth(ep, rec, 10, vel_atol=2e-6)
    row = _sidecar(tmp_path / "out")
    assert row["wrench_frame"] == "link_ft" and row["wrench_stored_in"] == "world"
    assert row["wrench_transform"] == f"{tf_topic} world -> link_ft"


@pytest.mark.slow
def test_a_wrench_frame_that_cannot_be_transformed_is_refused_naming_it(tmp_path):
    rec = mr.recording(seed=2, duration=2.0)
    topics = mr.bag_topics(rec)
    topics["/ft"] = TopicData("wrench", rec.wrench_t, rec.wrench, frames=("link_ft", "-"))
    write_bag(tmp_path / "bag", topics)
    msg = (
        "field 'wrench': wrench in frame 'link_ft' (header.frame_id), not the base frame 'world', and the "
        "recording has no transform world -> link_ft to express it in 'world': record one (e.g. on "
        "/tf_static), set `wrench_frame: tool` if the sensor's axes are the tool's, or `wrench_frame: world` "
        "if the wrench is in the base frame already"
    )
    with pytest.raises(DatasetInputError, match=re.escape(msg)):
        convert([tmp_path / "bag"], write_mapping(tmp_path, mr.bag_mapping()), tmp_path / "out")
    assert not (tmp_path / "out").exists()
    # the mapping may say the header is wrong: then it is stored as it is, and recorded so
    convert(
        [tmp_path / "bag"], write_mapping(tmp_path, mr.bag_mapping(wrench_frame="world")), tmp_path / "o2"
    )
    check_against_truth(read_episodes(tmp_path / "o2")[0], rec, 10, vel_atol=2e-6)
    assert _sidecar(tmp_path / "o2")["wrench_transform"] == "none"


def test_a_wrench_in_the_tool_frame_is_rotated_by_the_ee_orientation(tmp_path):
    rec = mr.recording(seed=4, duration=3.0)
    arrays = mr.npz_arrays(rec)
    arrays["ft"] = _in_sensor_frame(rec)
    np.savez(tmp_path / "ep0.npz", **arrays)
    convert(
        [tmp_path / "ep0.npz"], write_mapping(tmp_path, mr.npz_mapping(wrench_frame="tool")), tmp_path / "out"
    )
    check_against_truth(read_episodes(tmp_path / "out")[0], rec, 10)
    row = _sidecar(tmp_path / "out")
    assert (row["wrench_frame"], row["wrench_transform"]) == ("tool", "the EE orientation")
    # a table's wrench in any other frame cannot be transformed: refused
    with pytest.raises(
        DatasetInputError, match=re.escape("wrench in frame 'link_ft' (wrench_frame in the mapping)")
    ):
        convert(
            [tmp_path / "ep0.npz"],
            write_mapping(tmp_path, mr.npz_mapping(wrench_frame="link_ft")),
            tmp_path / "o2",
        )


def test_the_transform_is_composed_through_the_tf_tree(tmp_path):
    """world -> base_link static on /tf_static (one message), link_ft -> base_link on /tf (the other way
    round): the chain world -> base_link -> link_ft, the second link inverted."""
    rec = mr.recording(seed=3, duration=3.0)
    yaw = rotvec_to_quat(np.array([[0.0, 0.0, np.pi / 2]]))  # (1, 4) base_link in world
    q_b_ft = quat_mul(quat_conj(yaw), rec.quat)  # (N, 4) the sensor (aligned with the tool) in base_link
    topics = mr.bag_topics(rec)
    topics["/ft"] = TopicData("wrench", rec.wrench_t, _in_sensor_frame(rec), frames=("link_ft", "-"))
    static = np.concatenate([[[0.0, 0.0, 0.5]], yaw], 1)  # (1, 7)
    topics["/tf_static"] = TopicData("tf", rec.pose_t[:1], static, frames=("world", "base_link"))
    inverse = np.concatenate([np.zeros((len(rec.pose_t), 3)), quat_conj(q_b_ft)], 1)  # (N, 7)
    topics["/tf"] = TopicData("tf", rec.pose_t, inverse, frames=("link_ft", "base_link"))
    write_bag(tmp_path / "bag", topics)
    convert([tmp_path / "bag"], write_mapping(tmp_path, mr.bag_mapping()), tmp_path / "out")
    check_against_truth(read_episodes(tmp_path / "out")[0], rec, 10, vel_atol=2e-6)
    assert _sidecar(tmp_path / "out")["wrench_transform"] == (
        "/tf_static world -> base_link * /tf base_link -> link_ft (the inverse of link_ft -> base_link)"
    )


def test_a_frame_the_recording_does_not_state_is_recorded_as_assumed(tmp_path):
    rec = mr.recording(seed=1, duration=2.0)
    np.savez(tmp_path / "ep0.npz", **mr.npz_arrays(rec))
    convert([tmp_path / "ep0.npz"], write_mapping(tmp_path, mr.npz_mapping()), tmp_path / "out")
    row = _sidecar(tmp_path / "out")
    assert row["wrench_frame"] == "world (assumed: the recording does not say)"
    assert (row["wrench_stored_in"], row["wrench_transform"]) == ("world", "none")

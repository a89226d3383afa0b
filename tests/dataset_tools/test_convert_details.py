"""Smaller convert fixes of issue 27 (point 6): a CSV delimiter, a boundary error with that episode's value,
the tf pairs a bag has, the receive-time note on one line, a quaternion order per orientation block."""

from __future__ import annotations

import logging
import re
import sys

import numpy as np
import pandas as pd
import pytest

from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.convert.bags import TopicData, write_bag
from dataset_tools.errors import DatasetInputError
from dataset_tools.rotations import quat_mul, rotvec_to_quat

from . import multirate as mr
from .test_convert import Q_REF, check_converted, tabular_mapping, truth, write_csvs, write_mapping


def test_space_separated_csv_with_a_delimiter(tmp_path):
    eps = [truth(s) for s in range(2)]
    (tmp_path / "logs").mkdir()
    for i, e in enumerate(eps):
        text = pd.DataFrame(e["cols"]).to_csv(index=False, sep=" ")
        (tmp_path / "logs" / f"ep_{i}.csv").write_text(text.replace(" ", "  "))  # runs of spaces, as aligned
    mp = write_mapping(tmp_path, tabular_mapping(delimiter=" "))
    convert([tmp_path / "logs"], mp, tmp_path / "out")  # was: one column, every reference missing
    check_converted(tmp_path / "out", eps)


def test_a_semicolon_delimiter_and_a_bad_one(tmp_path):
    e = truth(0)
    (tmp_path / "logs").mkdir()
    pd.DataFrame(e["cols"]).to_csv(tmp_path / "logs" / "ep.csv", index=False, sep=";")
    convert([tmp_path / "logs"], write_mapping(tmp_path, tabular_mapping(delimiter=";")), tmp_path / "out")
    check_converted(tmp_path / "out", [e])
    with pytest.raises(DatasetInputError, match=re.escape("field 'delimiter': 3, expected the CSV column")):
        convert([tmp_path / "logs"], write_mapping(tmp_path, tabular_mapping(delimiter=3)), tmp_path / "o2")


def test_a_boundary_time_error_prints_that_episodes_value(tmp_path):
    eps = [truth(s) for s in range(2)]
    write_csvs(tmp_path / "logs", eps)  # t = 100.0 .. 101.4 s
    b = {"offset": {"ep_000": 0.5, "ep_001": 9.0}}
    mp = write_mapping(tmp_path, tabular_mapping(boundary=b))
    with pytest.raises(DatasetInputError) as e:
        convert([tmp_path / "logs"], mp, tmp_path / "out")
    assert "1 problem(s)" in str(e.value)
    assert (
        "episode ep_001, row -, field 'observation.phase': boundary offset 9.0 leaves one part empty, "
        "expected a boundary strictly inside the episode (frames from 100.000000 s to 101.400000 s)"
    ) in str(e.value)  # was: boundary offset {'ep_000': 0.5, 'ep_001': 9.0}


def test_no_transform_lists_the_pairs_the_topic_has(tmp_path):
    r = mr.recording(seed=5, duration=2.0)
    topics = mr.bag_topics(r)
    pose = np.concatenate([r.pos, r.quat], 1)
    topics["/tf"] = TopicData("tf", r.pose_t, pose, frames=("base_link", "tool0"))
    write_bag(tmp_path / "bag", topics)
    m = mr.bag_mapping(
        position="/tf[world->tool0].transform.translation",
        orientation={"quaternion": "/tf[world->tool0].transform.rotation"},
    )
    msg = (
        "no transform world -> tool0 on '/tf' in this episode: expected one published directly between these "
        "two frames (the tf tree is not composed); the pairs there are: base_link -> tool0"
    )
    with pytest.raises(DatasetInputError, match=re.escape(msg)):
        convert([tmp_path / "bag"], write_mapping(tmp_path, m), tmp_path / "out")


def test_the_receive_time_warning_is_one_clean_line(tmp_path, capsys):
    write_bag(tmp_path / "bag", mr.bag_topics(mr.recording(duration=2.0)))
    mp = write_mapping(tmp_path, mr.bag_mapping())
    root_handler = logging.StreamHandler(sys.stderr)  # as an import (lerobot) may set up: not printed twice
    logging.getLogger().addHandler(root_handler)
    try:
        assert main(["convert", "--mapping", str(mp), "--input", str(tmp_path / "bag"), "--root",
                     str(tmp_path / "out")]) == 0  # fmt: skip
    finally:
        logging.getLogger().removeHandler(root_handler)
    err = capsys.readouterr().err
    line = (
        "warning: topic '/phase' is timed by the bag's receive times (its messages have no header), not "
        "header stamps\n"
    )
    assert line in err and err.count("/phase") == 1
    assert "Warning" not in err and "warnings.warn" not in err  # was: a UserWarning with its source line


def _pose_wxyz_target_xyzw(tmp_path, e: dict) -> None:
    """A log whose measured pose quaternion is w-first and whose commanded pose quaternion is x-first (as a
    ROS command topic next to a robot's own state), the commanded pose c_t = pose_0 + cumsum(a)."""
    c = dict(e["cols"])
    target = e["states"][0, 6:12] + np.cumsum(e["actions"], axis=0)  # (T, 6) relative to R_ref
    tq = quat_mul(Q_REF[None], rotvec_to_quat(target[:, 3:]))  # (T, 4) wxyz in the world
    c.update({n: v for n, v in zip(["cx", "cy", "cz"], target[:, :3].T, strict=True)})
    c.update({n: tq[:, i] for n, i in zip(["cqx", "cqy", "cqz", "cqw"], [1, 2, 3, 0], strict=True)})
    (tmp_path / "logs").mkdir()
    pd.DataFrame(c).to_csv(tmp_path / "logs" / "ep.csv", index=False)


@pytest.mark.slow
def test_a_quaternion_order_per_orientation_block(tmp_path):
    e = truth(0)
    _pose_wxyz_target_xyzw(tmp_path, e)
    target = {
        "position": ["cx", "cy", "cz"],
        "orientation": {"quaternion": ["cqx", "cqy", "cqz", "cqw"], "order": "xyzw"},
    }
    m = tabular_mapping(target=target)  # quaternion_order: the default wxyz, for the pose
    del m["action"]
    convert([tmp_path / "logs"], write_mapping(tmp_path, m), tmp_path / "out")  # was: an unknown key 'order'
    check_converted(tmp_path / "out", [e])
    # the top-level order stays the default of a block that does not say: the pose w-first by its own order
    m.update(quaternion_order="xyzw", orientation={"quaternion": ["qw", "qx", "qy", "qz"], "order": "wxyz"})
    convert([tmp_path / "logs"], write_mapping(tmp_path, m), tmp_path / "o2")
    check_converted(tmp_path / "o2", [e])


def test_a_bad_quaternion_order_names_its_block(tmp_path):
    e = truth(0)
    _pose_wxyz_target_xyzw(tmp_path, e)
    target = {"position": ["cx", "cy", "cz"], "orientation": {"rotvec": ["cx", "cy", "cz"], "order": "xyzw"}}
    m = tabular_mapping(target=target, orientation={"quaternion": ["qw", "qx", "qy", "qz"], "order": "zyxw"})
    del m["action"]
    with pytest.raises(DatasetInputError) as err:
        convert([tmp_path / "logs"], write_mapping(tmp_path, m), tmp_path / "out")
    assert "2 problem(s)" in str(err.value)
    assert (
        "field 'orientation.order': 'zyxw', expected 'wxyz' or 'xyzw' (this block's quaternion order; "
        "without it the mapping's quaternion_order)"
    ) in str(err.value)
    assert (
        "field 'target.orientation.order': 'xyzw' given with a rotvec, "
        "expected no order (it is a quaternion's)"
    ) in str(err.value)
    assert not (tmp_path / "out").exists()

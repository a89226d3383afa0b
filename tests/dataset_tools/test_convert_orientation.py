"""Orientation: by default relative to the dataset's first pose (recorded in meta), and a rotation vector
near pi (where it wraps by 2 pi) refused with a reference that fixes it (issue 27, point 2)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes
from dataset_tools.rotations import quat_mul, quat_to_rotvec, rotvec_to_quat

from .test_convert import write_mapping
from .test_convert_time import rtde_log, rtde_mapping

TOOL_DOWN = rotvec_to_quat(np.array([[np.pi, 0.0, 0.0]]))  # (1, 4)


def _log_with_orientation(path, rel: np.ndarray, hz: float = 100.0) -> None:
    """A UR-like log whose TCP rotation vector is the world orientation TOOL_DOWN * exp(rel) (canonical,
    |r| <= pi, as a robot logs it: it flips sign where the tool passes pi from the identity)."""
    df = rtde_log(hz=hz, duration=(len(rel) - 1) / hz)
    r = quat_to_rotvec(quat_mul(TOOL_DOWN, rotvec_to_quat(rel)))  # (N, 3)
    df["rx"], df["ry"], df["rz"] = r.T
    df.to_csv(path, index=False)


def _wobble(n: int) -> np.ndarray:
    """A hand-guided tool pointing down: small rotations about y around the tool-down pose."""
    return np.stack([np.zeros(n), 0.05 * np.sin(np.linspace(0, 6 * np.pi, n)), np.zeros(n)], 1)  # (N, 3)


@pytest.mark.slow
def test_a_tool_down_log_is_continuous_by_default_and_its_reference_recorded(tmp_path):
    _log_with_orientation(tmp_path / "ur.csv", _wobble(1081))
    convert([tmp_path / "ur.csv"], write_mapping(tmp_path, rtde_mapping()), tmp_path / "out")
    (ep,) = read_episodes(tmp_path / "out")
    rot = ep.states[:, 9:12]
    assert np.abs(np.diff(rot, axis=0)).max() < 0.01  # was (identity reference): 2 pi jumps
    np.testing.assert_allclose(rot, _wobble(1081) - _wobble(1)[0], atol=1e-5)  # relative to the first pose
    info = json.loads((tmp_path / "out" / "meta" / "seq2seq_info.json").read_text())
    np.testing.assert_allclose(info["reference_quaternion"], TOOL_DOWN[0], atol=1e-6)
    assert info["reference_from"] == "the first pose of episode ur"


def test_the_identity_reference_of_a_tool_down_log_is_refused_with_the_fix(tmp_path):
    _log_with_orientation(tmp_path / "ur.csv", _wobble(1081))
    mp = write_mapping(tmp_path, rtde_mapping(reference_quaternion="identity"))
    with pytest.raises(DatasetInputError) as e:
        convert([tmp_path / "ur.csv"], mp, tmp_path / "out")  # was: silent 2 pi flips, validate OK
    msg = str(e.value)
    assert (
        "episode ur, row 0 (t=1600000000.000000 s), field 'orientation': rotation vector norm 3.142 rad, "
        "within 0.2 rad of pi from R_ref (the mapping's reference_quaternion) (1081 frame(s)), expected "
        "below 2.942: there it wraps by 2 pi from one frame to the next; set reference_quaternion: "
        "[0.000000, 1.000000, 0.000000, 0.000000] in the mapping (this episode's mean orientation: it keeps "
        "the episode within 0.050 rad)"
    ) in msg
    assert not (tmp_path / "out").exists()


def test_a_log_that_turns_by_180_degrees_is_refused_and_the_suggested_reference_works(tmp_path):
    n = 401
    turn = np.stack([np.zeros(n), np.zeros(n), np.linspace(0.0, 3.0, n)], 1)  # 172 degrees about z
    _log_with_orientation(tmp_path / "franka.csv", turn, hz=20.0)
    mp = write_mapping(tmp_path, rtde_mapping(boundary={"index": 100}))
    with pytest.raises(DatasetInputError) as e:
        convert([tmp_path / "franka.csv"], mp, tmp_path / "out")
    msg = str(e.value)
    assert "rotation vector norm 2.94" in msg and "R_ref (this first pose)" in msg
    suggested = json.loads(re.search(r"set reference_quaternion: (\[[^\]]*\])", msg).group(1))
    mp = write_mapping(tmp_path, rtde_mapping(boundary={"index": 100}, reference_quaternion=suggested))
    convert([tmp_path / "franka.csv"], mp, tmp_path / "out")
    (ep,) = read_episodes(tmp_path / "out")
    assert np.abs(np.diff(ep.states[:, 9:12], axis=0)).max() < 0.01
    assert np.abs(ep.states[:, 11]).max() == pytest.approx(1.5, abs=1e-3)  # +-90 degrees about the mean

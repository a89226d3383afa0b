"""`validate`'s physical sanity findings: a wrong time base, rotation-vector wraps near pi, fast rotations,
actions that are not displacements (issue 27, validate)."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.reader import data_files
from dataset_tools.rotations import quat_to_rotvec, rotvec_to_quat
from dataset_tools.validate import validate
from dataset_tools.writer import write_episodes

from .test_convert import write_mapping
from .test_convert_time import rtde_log, rtde_mapping


def smooth_episode(hz: float = 10.0, T: int = 60, rot: np.ndarray | None = None) -> dict:
    """A tool moving smoothly, its velocity the derivative of its position, at `hz` frames per second."""
    s = np.arange(T) / hz
    pos = np.stack([0.4 + 0.05 * np.sin(s), 0.02 * s, 0.2 + 0 * s], 1)  # (T, 3) m
    vel = np.stack([0.05 * np.cos(s), 0.02 + 0 * s, 0 * s], 1)  # (T, 3) m/s
    r = np.zeros((T, 3)) if rot is None else rot  # (T, 3)
    states = np.concatenate([np.zeros((T, 6)), pos, r, vel, np.zeros((T, 3))], 1)  # (T, 18)
    target = pos + 0.001  # (T, 3) the commanded position leads by 1 mm
    act = np.diff(target, axis=0, prepend=pos[:1])  # (T, 3)
    return {
        "states": states.astype(np.float32),
        "actions": np.concatenate([act, np.zeros((T, 3))], 1).astype(np.float32),
        "phases": (np.arange(T) >= T // 2).astype(np.float32),
    }


def _findings(root) -> list[str]:
    return [str(f) for f in validate(root, load_with_lerobot=False).findings]


def test_a_smooth_episode_has_no_finding(tmp_path):
    write_episodes(tmp_path / "ds", [smooth_episode()], fps=10)
    rep = validate(tmp_path / "ds")
    assert rep.ok and rep.clean and rep.findings == []


@pytest.mark.slow
def test_a_100hz_log_stored_at_10_fps_is_flagged_and_the_new_convert_is_not(tmp_path, capsys):
    # what convert wrote before it kept a table's measured rate: 100 Hz rows stored as 10 fps frames
    write_episodes(tmp_path / "old", [smooth_episode(hz=100.0, T=300)], fps=10)
    (f,) = _findings(tmp_path / "old")
    assert (
        "episode 0, row -, field 'observation.state[12:15]': the position changes 0.1 x as fast as the "
        "stored velocity says at fps 10 (fit over the episode, correlation 1.00), expected about 1x; likely "
        "cause: frames recorded at about 100 Hz stored as 10 fps"
    ) in f
    assert validate(tmp_path / "old").ok  # well-formed: a finding, not a schema problem
    assert main(["validate", str(tmp_path / "old"), "--no-load"]) == 1
    out, err = capsys.readouterr()
    assert "1 episode(s), 300 frame(s): 1 finding(s)" in out and "1 physical finding(s)" in err
    assert main(["validate", str(tmp_path / "old"), "--no-load", "--allow-findings"]) == 0
    # the same kind of log through today's convert: stored at its own rate, nothing to flag
    rtde_log().to_csv(tmp_path / "ur.csv", index=False)
    convert([tmp_path / "ur.csv"], write_mapping(tmp_path, rtde_mapping()), tmp_path / "new")
    assert validate(tmp_path / "new").clean


def test_a_rotation_vector_that_wraps_near_pi_is_flagged_with_the_fix(tmp_path):
    angle = np.linspace(2.8, 3.5, 60)  # the tool turns about x through pi from R_ref
    rot = quat_to_rotvec(rotvec_to_quat(angle[:, None] * np.array([1.0, 0.0, 0.0])))  # (T, 3), |r| <= pi
    write_episodes(tmp_path / "ds", [smooth_episode(rot=rot)], fps=10)
    near, wrap = _findings(tmp_path / "ds")
    k_near = int(np.flatnonzero(angle > np.pi - 0.2)[0])
    k_wrap = int(np.flatnonzero(angle > np.pi)[0])
    n_near = int(np.sum(np.abs(angle - np.pi) < 0.2))  # on both sides of the wrap
    assert f"episode 0, row {k_near}, field 'observation.state[9:12]': rotation-vector norm " in near
    assert (
        f"within 0.2 rad of pi, expected orientations well below pi from R_ref ({n_near} frame(s)); likely "
        "cause: orientation near pi from the reference, where the rotation vector wraps by 2 pi: set "
        "reference_quaternion (convert's mapping) to the tool's usual orientation, e.g. the first pose"
    ) in near
    assert f"episode 0, row {k_wrap}, field 'observation.state[9:12]': rotation vector moved 6.2" in wrap
    cause = (
        r"likely cause: the rotation vector wrapped at pi \(\|r\| 3\.1\d\d -> 3\.1\d\d rad\) while the tool"
    )
    assert re.search(cause + r" turned 0\.012 rad: set reference_quaternion", wrap), wrap


def test_a_fast_rotation_is_flagged_as_such(tmp_path):
    rot = np.zeros((60, 3))
    rot[30:, 2] = 1.0  # a 1 rad turn in one frame
    write_episodes(tmp_path / "ds", [smooth_episode(rot=rot)], fps=10)
    (f,) = _findings(tmp_path / "ds")
    assert (
        "episode 0, row 30, field 'observation.state[9:12]': rotation vector moved 1.000 rad in one frame, "
        "expected at most 0.5 (1 such frame(s)); likely cause: the tool turned 1.000 rad in one frame: too "
        "fast for the rate, or bad orientation samples (check quaternion_order / the orientation columns)"
    ) in f


def test_actions_that_are_absolute_poses_or_in_other_units_are_flagged(tmp_path):
    absolute, mm = smooth_episode(), smooth_episode()
    absolute["actions"][:, :3] = absolute["states"][:, 6:9] + 0.001  # the commanded pose itself
    mm["actions"] *= 1000.0  # displacements in mm, the pose in m
    write_episodes(tmp_path / "ds", [absolute, mm], fps=10)
    a, b = _findings(tmp_path / "ds")
    assert "episode 0, row -, field 'action': actions equal the position within 0.00173 m (median" in a
    assert "likely cause: absolute target poses stored as actions: map the commanded pose as 'target:'" in a
    assert (
        "episode 1, row -, field 'action': the actions add up to 1.01e+03 x the position change they command"
        in b
    )
    assert "likely cause: the actions in other units than the pose (scale.action_position)" in b


def test_timestamps_at_another_rate_than_fps_name_the_likely_cause(tmp_path):
    root = write_episodes(tmp_path / "ds", [smooth_episode()], fps=10)
    (f,) = data_files(root)
    df = pd.read_parquet(f)
    df["timestamp"] = np.arange(len(df)) / 100.0
    df.to_parquet(f)
    msg = (
        "timestamps not spaced 1/fps = 0.1000 s: the median interval is 0.010000 s (100.000 Hz), 90% off; "
        "likely cause: info.json's fps (10) is not the rate the frames were stored at"
    )
    probs = [str(p) for p in validate(root, load_with_lerobot=False).problems]
    assert any(msg in p for p in probs), probs


@pytest.mark.parametrize("scale", [0.05, 20.0])
def test_unrelated_signals_are_not_judged(tmp_path, scale):
    """Random states (no physical relation between position and velocity) give no velocity finding."""
    rng = np.random.default_rng(0)
    ep = smooth_episode()
    ep["states"][:, 12:15] = scale * rng.normal(size=(60, 3))
    write_episodes(tmp_path / "ds", [ep], fps=10)
    assert _findings(tmp_path / "ds") == []

"""A table with a time column keeps its measured rate; a boundary in seconds lands on the stored timestamp;
the mapping's `fps` is checked against the rows' rate (issue 27, point 1)."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes

from .test_convert import write_mapping

POSE = ["x", "y", "z", "rx", "ry", "rz"]
VEL = ["vx", "vy", "vz", "wx", "wy", "wz"]
WRENCH = ["fx", "fy", "fz", "tx", "ty", "tz"]


def rtde_log(
    hz: float = 100.0, duration: float = 10.8, t0: float = 1.6e9, jitter: float = 0.0, seed: int = 0
):
    """A UR RTDE-like log: TCP pose (rotation vector), TCP speed, TCP force, at `hz` with real times."""
    rng = np.random.default_rng(seed)
    n = round(duration * hz) + 1
    s = np.arange(n) / hz
    if jitter:
        s[1:-1] += rng.uniform(-jitter, jitter, n - 2) / hz
    pos = np.stack([0.4 + 0.02 * np.sin(s), 0.01 * s, 0.2 + 0 * s], 1)  # (N, 3) m
    vel = np.stack([0.02 * np.cos(s), 0.01 + 0 * s, 0 * s], 1)  # (N, 3) m/s
    cols = {"timestamp": t0 + s}
    cols.update({n_: v for n_, v in zip(POSE, np.concatenate([pos, np.zeros((n, 3))], 1).T, strict=True)})
    cols.update({n_: v for n_, v in zip(VEL, np.concatenate([vel, np.zeros((n, 3))], 1).T, strict=True)})
    cols.update({n_: rng.normal(size=n) for n_ in WRENCH})
    cols.update({f"d{c}": np.zeros(n) for c in POSE})
    return pd.DataFrame(cols)


def rtde_mapping(**over) -> dict:
    m = {
        "wrench": WRENCH,
        "position": POSE[:3],
        "orientation": {"rotvec": POSE[3:]},
        "velocity": VEL,
        "action": [f"d{c}" for c in POSE],
        "timestamp": "timestamp",
        "boundary": {"offset": 5.0},
    }
    m.update(over)
    return m


@pytest.mark.slow
def test_table_with_times_keeps_its_measured_rate_and_the_boundary_agrees(tmp_path):
    rtde_log(jitter=0.1).to_csv(tmp_path / "ur.csv", index=False)
    mp = write_mapping(tmp_path, rtde_mapping())
    convert([tmp_path / "ur.csv"], mp, tmp_path / "out")
    info = json.loads((tmp_path / "out" / "meta" / "info.json").read_text())
    assert info["fps"] == 100  # was 10: 1,081 rows stored as 108 s
    (ep,) = read_episodes(tmp_path / "out")
    assert len(ep) == 1081
    df = pd.read_parquet(next((tmp_path / "out" / "data").rglob("*.parquet")))
    first_skill = int(np.flatnonzero(np.stack(df["observation.phase"].to_numpy()).reshape(-1) == 1)[0])
    assert df["timestamp"].iloc[first_skill] == pytest.approx(5.0, abs=1e-6)  # was 50.0 s
    seq = json.loads((tmp_path / "out" / "meta" / "seq2seq_info.json").read_text())
    assert seq["fps"] == 100 and "measured" in seq["fps_from"]


def test_mapping_fps_against_the_rows_rate_names_both_rates_and_both_fixes(tmp_path, capsys):
    rtde_log().to_csv(tmp_path / "ur.csv", index=False)
    mp = write_mapping(tmp_path, rtde_mapping(fps=10))
    rc = main(["convert", "--mapping", str(mp), "--input", str(tmp_path / "ur.csv"), "--root",
               str(tmp_path / "out")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1 and not (tmp_path / "out").exists()
    assert (
        "rows logged at 100.000 Hz (1 / median interval of 'timestamp'), but the frames are at 10 Hz "
        "(fps: 10 in the mapping): without --fps every row is one frame, so the rates must agree within 5%; "
        "resample with `--fps 10`, or correct the mapping's fps to 100 (or remove it)"
    ) in err
    # the first fix works: resampled onto 10 Hz, the boundary still at 5.0 s
    convert([tmp_path / "ur.csv"], mp, tmp_path / "o10", fps=10)
    (ep,) = read_episodes(tmp_path / "o10")
    assert len(ep) == 109 and int(np.flatnonzero(ep.phases == 1)[0]) == 50


@pytest.mark.slow
def test_episodes_at_another_rate_than_the_first_are_refused(tmp_path):
    (tmp_path / "logs").mkdir()
    rtde_log(hz=100).to_csv(tmp_path / "logs" / "a.csv", index=False)
    rtde_log(hz=125).to_csv(tmp_path / "logs" / "b.csv", index=False)
    mp = write_mapping(tmp_path, rtde_mapping())
    with pytest.raises(DatasetInputError) as e:
        convert([tmp_path / "logs"], mp, tmp_path / "out")
    assert "rows logged at 125.00" in str(e.value)
    assert "(the rate measured from episode a, 100.000 Hz)" in str(e.value)
    assert "convert the episodes of each rate separately" in str(e.value)
    assert not (tmp_path / "out").exists()


def test_a_rate_that_is_no_whole_number_is_refused(tmp_path):
    rtde_log(hz=2.5, duration=10.0).to_csv(tmp_path / "slow.csv", index=False)
    mp = write_mapping(tmp_path, rtde_mapping())
    msg = (
        "rows logged at 2.500 Hz (1 / median interval of 'timestamp'), not within 5% of a whole number of "
        "frames per second, expected one (a LeRobot dataset has an integer fps): resample the table with "
        "`--fps N`"
    )
    with pytest.raises(DatasetInputError, match=re.escape(msg)):
        convert([tmp_path / "slow.csv"], mp, tmp_path / "out")


def test_a_gap_in_the_rows_is_refused_with_the_fix(tmp_path):
    df = rtde_log()
    df = df.drop(index=range(300, 400)).reset_index(drop=True)  # 1 s of rows lost (a paused logger)
    df.to_csv(tmp_path / "ur.csv", index=False)
    mp = write_mapping(tmp_path, rtde_mapping())
    msg = (
        "row 300, field 'timestamp': gap of 1.010000 s between rows 299 and 300 (about 100 row(s) missing; 1 "
        "such gap(s)), expected rows about 0.010000 s apart: without --fps every row is one frame, so the "
        "stored timestamps would leave the gap out; resample with `--fps N` (it bridges gaps up to a "
        "stream's max_gap), or cut the episode at the gap"
    )
    with pytest.raises(DatasetInputError, match=re.escape(msg)):  # was: stored as if no row were missing
        convert([tmp_path / "ur.csv"], mp, tmp_path / "out")

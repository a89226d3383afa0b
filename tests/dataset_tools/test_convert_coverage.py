"""The common clock of multi-rate streams: what it drops is reported per episode, and too much of an episode
dropped is refused (issue 27, point 4)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes

from . import multirate as mr
from .test_convert import write_mapping


def _pose_stops_at(rec: mr.Recording, t_stop: float) -> dict[str, np.ndarray]:
    """The recording's arrays with the pose stream ending `t_stop` s after the start."""
    a = mr.npz_arrays(rec)
    keep = a["pose_t"] <= rec.t0 + t_stop + 1e-9
    for k in ("pose_t", "pos", "quat", "twist"):
        a[k] = a[k][keep]
    return a


def test_a_stream_that_stops_early_is_refused_naming_it_and_the_share(tmp_path):
    rec = mr.recording(duration=8.3)
    np.savez(tmp_path / "ep0.npz", **_pose_stops_at(rec, 4.65))
    mp = write_mapping(tmp_path, mr.npz_mapping())
    msg = (
        "streams cover 4.650 s of the episode's 8.300 s: nothing dropped at the start, 3.650 s at the end "
        "('pose' ended first, 4.650 s after the first sample): 44.0% of the episode dropped, more than "
        "max_trim 0.1; expected every stream to cover the episode: cut the recording to where every stream "
        "has data, or allow it with `max_trim: 0.44` in the mapping (`--max-trim 0.44`)"
    )
    with pytest.raises(DatasetInputError, match=re.escape(msg)):
        convert([tmp_path / "ep0.npz"], mp, tmp_path / "out")  # was: 4.6 s kept, nothing said
    assert not (tmp_path / "out").exists()


def test_what_is_dropped_is_reported_and_recorded_when_allowed(tmp_path, capsys):
    rec = mr.recording(duration=8.3)
    np.savez(tmp_path / "ep0.npz", **_pose_stops_at(rec, 4.65))
    mp = write_mapping(tmp_path, mr.npz_mapping(max_trim=0.5))
    assert main(["convert", "--mapping", str(mp), "--input", str(tmp_path / "ep0.npz"), "--root",
                 str(tmp_path / "out")]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert (
        "note: episode ep0: streams cover 4.650 s of the episode's 8.300 s: nothing dropped at the start, "
        "3.650 s at the end ('pose' ended first, 4.650 s after the first sample) (44.0% dropped)"
    ) in err
    (ep,) = read_episodes(tmp_path / "out")
    assert len(ep) == 47  # 0 .. 4.6 s at 10 Hz
    row = json.loads((tmp_path / "out" / "meta" / "seq2seq_episodes.jsonl").read_text().splitlines()[0])
    assert row["dropped_head_s"] == 0.0 and row["dropped_tail_s"] == pytest.approx(3.65, abs=1e-6)
    # the command line's --max-trim overrides the mapping's
    rc = main(["convert", "--mapping", str(mp), "--input", str(tmp_path / "ep0.npz"), "--root",
               str(tmp_path / "o2"), "--max-trim", "0.2"])  # fmt: skip
    assert rc == 1 and "more than max_trim 0.2" in capsys.readouterr().err


def test_a_late_start_names_the_stream_that_started_last(tmp_path):
    rec = mr.recording(duration=4.0)
    a = mr.npz_arrays(rec)
    keep = a["cmd_t"] >= rec.t0 + 1.0 - 1e-9
    a["cmd_t"], a["cmd_pos"], a["cmd_quat"] = a["cmd_t"][keep], a["cmd_pos"][keep], a["cmd_quat"][keep]
    np.savez(tmp_path / "ep0.npz", **a)
    mp = write_mapping(tmp_path, mr.npz_mapping())
    with pytest.raises(
        DatasetInputError, match=re.escape("1.000 s dropped at the start ('cmd' started last)")
    ):
        convert([tmp_path / "ep0.npz"], mp, tmp_path / "out")


def test_max_trim_must_be_a_share(tmp_path):
    mp = write_mapping(tmp_path, mr.npz_mapping(max_trim=5))
    with pytest.raises(
        DatasetInputError, match=re.escape("5, expected a share of the episode between 0 and 1")
    ):
        convert([tmp_path], mp, tmp_path / "out")

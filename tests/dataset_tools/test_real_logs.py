"""Real recordings (tests/fixtures/real_logs, each with its SOURCE.md) convert with their documented mapping
into data whose time base, rotation continuity and wrench frame are right, and the traps they hold are
refused (issue 27, the corpus)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate

REAL = Path(__file__).resolve().parents[1] / "fixtures" / "real_logs"
# name -> (rows, rate in Hz): what SOURCE.md says of each recording
CORPUS = {"ur_rtde_10hz": (256, 10), "ur_rtde_125hz": (10, 125)}


def _raw(name: str) -> pd.DataFrame:
    return pd.read_csv(REAL / name / "robot_data.csv", sep=r"\s+")


def _mapping(tmp_path: Path, name: str, **over) -> Path:
    """The recording's documented mapping, with `over` changed (None removes a key)."""
    raw = yaml.safe_load((REAL / name / "mapping.yaml").read_text())
    raw.update(over)
    raw = {k: v for k, v in raw.items() if v is not None}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _convert(tmp_path: Path, name: str, **over) -> Path:
    out = tmp_path / f"out_{name}"
    convert([REAL / name / "robot_data.csv"], _mapping(tmp_path, name, **over), out)
    return out


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_each_real_recording_converts_with_its_mapping_into_right_data(tmp_path, name):
    rows, rate = CORPUS[name]
    assert (REAL / name / "SOURCE.md").exists() and (REAL / name / "LICENSE").exists()
    raw = _raw(name)
    dt = np.median(np.diff(raw["timestamp"]))
    assert dt == pytest.approx(1 / rate, rel=1e-6)  # the corpus is as documented
    out = _convert(tmp_path, name)
    # time base: the recording's own rate and times (no fps: in the mapping)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["fps"] == rate
    df = pd.read_parquet(next((out / "data").rglob("*.parquet")))
    t = raw["timestamp"].to_numpy()
    np.testing.assert_allclose(df["timestamp"].to_numpy(), t - t[0], atol=1e-4)
    (ep,) = read_episodes(out)
    assert len(ep) == rows
    # rotation continuity: the tool sits ~pi from the identity; R_ref = the first pose keeps it near 0
    rv = ep.states[:, 9:12]  # (T, 3)
    assert np.abs(np.diff(rv, axis=0)).max() < 0.5 and np.linalg.norm(rv, axis=1).max() < 0.1
    seq = json.loads((out / "meta" / "seq2seq_info.json").read_text())
    assert seq["reference_from"] == "the first pose of episode robot_data"
    # the wrench: RTDE's TCP force is in the base frame, stored as it is
    side = json.loads((out / "meta" / "seq2seq_episodes.jsonl").read_text().splitlines()[0])
    assert (side["wrench_frame"], side["wrench_stored_in"], side["wrench_transform"]) == (
        "base",
        "base",
        "none",
    )
    force = raw[[f"actual_TCP_force_{i}" for i in range(6)]].to_numpy()  # (T, 6)
    np.testing.assert_allclose(ep.states[:, :6], force, atol=1e-5)
    rep = validate(out)
    assert rep.clean, rep.problems + rep.findings


def test_the_125hz_log_flips_sign_at_pi_and_the_identity_reference_is_refused(tmp_path):
    raw = _raw("ur_rtde_125hz")
    rv = raw[[f"actual_TCP_pose_{i}" for i in (3, 4, 5)]].to_numpy()  # (10, 3)
    assert np.linalg.norm(np.diff(rv, axis=0), axis=1).max() > 6.0  # the controller's own 2 pi jump
    with pytest.raises(DatasetInputError) as exc:
        _convert(tmp_path, "ur_rtde_125hz", reference_quaternion="identity")
    msg = str(exc.value)
    assert (
        "episode robot_data, row 0 (t=12621.061000 s), field 'orientation': rotation vector norm 3.142" in msg
    )
    assert "set reference_quaternion: [0.000022, -0.717144, -0.696925, -0.000020] in the mapping" in msg
    assert not (tmp_path / "out_ur_rtde_125hz").exists()


def test_the_10hz_log_with_a_wrong_declared_rate_is_refused_naming_both_rates(tmp_path):
    with pytest.raises(DatasetInputError, match=re.escape("rows logged at 10.000 Hz")) as exc:
        _convert(tmp_path, "ur_rtde_10hz", fps=125)
    assert "resample with `--fps 125`, or correct the mapping's fps to 10" in str(exc.value)
    # resampling (onto a rate the log can give) keeps the recording's 25.5 s
    out = tmp_path / "o5"
    convert([REAL / "ur_rtde_10hz" / "robot_data.csv"], _mapping(tmp_path, "ur_rtde_10hz"), out, fps=5)
    (ep,) = read_episodes(out)
    assert len(ep) == 128  # 0, 0.2, ..., 25.4 s


def test_a_wrench_declared_in_a_sensor_frame_without_a_transform_is_refused(tmp_path):
    with pytest.raises(DatasetInputError) as exc:
        _convert(tmp_path, "ur_rtde_10hz", wrench_frame="link_ft")
    assert (
        "field 'wrench': wrench in frame 'link_ft' (wrench_frame in the mapping), not the base frame 'base', "
        "and the recording has no transform base -> link_ft"
    ) in str(exc.value)


def test_validate_flags_the_125hz_log_stored_the_naive_way(tmp_path):
    """The raw rotation vector stored as the state's orientation (what a converter without R_ref does):
    validate names the 2 pi step and the norm near pi."""
    out = _convert(tmp_path, "ur_rtde_125hz")
    naive = tmp_path / "naive"
    shutil.copytree(out, naive)
    (pq,) = list((naive / "data").rglob("*.parquet"))
    df = pd.read_parquet(pq)
    raw = _raw("ur_rtde_125hz")
    rv = raw[[f"actual_TCP_pose_{i}" for i in (3, 4, 5)]].to_numpy(np.float32)  # (10, 3)
    states = np.stack(df["observation.state"].to_numpy())  # (10, 18)
    states[:, 9:12] = rv
    df["observation.state"] = list(states)
    df.to_parquet(pq)
    rep = validate(naive, load_with_lerobot=False)
    text = "\n".join(str(f) for f in rep.findings)
    assert (
        "episode 0, row 0, field 'observation.state[9:12]': rotation-vector norm 3.142 rad, within 0.2 rad"
        in text
    )
    assert (
        "episode 0, row 4, field 'observation.state[9:12]': rotation vector moved 6.283 rad in one frame, "
        "expected at most 0.5 (2 such frame(s)); likely cause: the rotation vector wrapped at pi"
    ) in text

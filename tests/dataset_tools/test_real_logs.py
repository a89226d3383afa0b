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
from dataset_tools.rotations import quat_to_rotvec
from dataset_tools.validate import validate

from .test_convert_euler import rodrigues, rx, ry, rz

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


KUKA = REAL / "kuka_iiwa_screwdriving"


def _kuka_raw() -> pd.DataFrame:
    return pd.read_csv(KUKA / "sensor_data.csv")


def _convert_kuka(tmp_path: Path, csv: Path | None = None, fps: int | None = 10, name: str = "out") -> Path:
    out = tmp_path / name
    convert([csv or KUKA / "sensor_data.csv"], KUKA / "mapping.yaml", out, fps=fps)
    return out


def _kuka_rotations(raw: pd.DataFrame) -> np.ndarray:
    """(N, 3, 3) the tool's orientation in the base, by hand: transforms3d's 'sxyz' is Rz(C) Ry(B) Rx(A)."""
    return np.stack([rz(c) @ ry(b) @ rx(a) for a, b, c in raw[["A", "B", "C"]].to_numpy()])


def test_the_kuka_log_is_as_documented_and_its_irregular_rows_are_refused_without_fps(tmp_path):
    assert (KUKA / "SOURCE.md").exists()
    assert "Copyright (c) 2025 Screw Dynamics SINDy Project Contributors" in (KUKA / "LICENSE").read_text()
    raw = _kuka_raw()
    dt = np.diff(raw["timestamp"].to_numpy()) / 1000  # (725,) s
    assert len(raw) == 726 and np.median(dt) == pytest.approx(0.021)
    assert (dt > 2.5 * 0.021).sum() == 181 and dt.max() == pytest.approx(0.153)
    assert np.abs(raw["C"] + np.pi).max() < 0.02  # the yaw sits next to its wrap at -pi
    with pytest.raises(DatasetInputError) as exc:
        _convert_kuka(tmp_path, fps=None)  # rows as frames: the stored times would leave the gaps out
    assert (
        "episode sensor_data, row 2, field 'timestamp': gap of 0.053000 s between rows 1 and 2 (about 2 "
        "row(s) missing; 181 such gap(s)), expected rows about 0.021000 s apart: without --fps every row is "
        "one frame, so the stored timestamps would leave the gap out; resample with `--fps N`"
    ) in str(exc.value)
    with pytest.raises(DatasetInputError) as exc:
        _convert_kuka(tmp_path, fps=20)  # max_gap: 2 control periods, 0.1 s
    assert (
        "episode sensor_data, row 449 (t=1677963767.099000 s), field 'wrench': stream 'rows': gap of "
        "0.105000 s between t=1677963767.099000 s and t=1677963767.204000 s, more than max_gap 0.100000 s "
        "(2 such gap(s))"
    ) in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_the_kuka_log_converts_at_10hz_with_its_times_rotation_and_wrench_frame_right(tmp_path):
    raw = _kuka_raw()
    out = _convert_kuka(tmp_path)
    # time base: 23.764 s of rows onto a 10 Hz clock from the first row's time; the boundary at 10 s
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["fps"] == 10
    df = pd.read_parquet(next((out / "data").rglob("*.parquet")))
    np.testing.assert_allclose(df["timestamp"].to_numpy(), np.arange(238) / 10, atol=1e-6)
    (ep,) = read_episodes(out)
    assert len(ep) == 238 and int(np.flatnonzero(ep.phases == 1)[0]) == 100
    # rotation: R_ref = the first row's Euler angles as a rotation (hand-built), the pose near 0 after it
    R = _kuka_rotations(raw)  # (726, 3, 3)
    seq = json.loads((out / "meta" / "seq2seq_info.json").read_text())
    assert seq["reference_from"] == "the first pose of episode sensor_data"
    ref = rodrigues(quat_to_rotvec(np.asarray(seq["reference_quaternion"])[None])[0])
    np.testing.assert_allclose(ref, R[0], atol=1e-6)
    rv = ep.states[:, 9:12]  # (238, 3)
    assert np.linalg.norm(rv, axis=1).max() < 0.005 and np.abs(np.diff(rv, axis=0)).max() < 0.002
    # the wrench: iiwa_stack's is in the tool frame (SOURCE.md), rotated into the base by the EE orientation
    side = json.loads((out / "meta" / "seq2seq_episodes.jsonl").read_text().splitlines()[0])
    assert (side["wrench_frame"], side["wrench_stored_in"], side["wrench_transform"]) == (
        "tool",
        "base",
        "the EE orientation",
    )
    f_tool = raw[["Fx", "Fy", "Fz"]].to_numpy()  # (726, 3): the ~25 N push along the tool's -z
    f_base = np.einsum("nij,nj->ni", R, f_tool)  # (726, 3)
    assert np.median(f_tool[:, 2]) < -24 and np.median(f_base[:, 1]) < -24  # the tool's z is the base's y
    np.testing.assert_allclose(ep.states[:, :3].mean(axis=0), f_base.mean(axis=0), atol=0.3)
    # the twist is the base frame's already (iiwa_cam differentiates the base-frame pose): as logged
    twist = raw[["Vx", "Vy", "Vz", "Wx", "Wy", "Wz"]].to_numpy()
    np.testing.assert_allclose(ep.states[0, 12:], twist[0], atol=1e-6)
    # validate: no problem; one finding, and it is right: the push is steady (impedance, 1000 N/m on z)
    rep = validate(out)
    assert rep.problems == []
    assert [str(f).split(": ", 1)[1] for f in rep.findings] == [
        "episode 0, row -, field 'observation.state[0:3]': force |f| = 24.84 N in every frame (std 0.121 N "
        "over 238 frames), expected a measured force that varies with contact; likely cause: an offset the "
        "sensor was not tared for (bias it before recording, or subtract the unloaded reading), a steady "
        "load such as the tool's weight without gravity compensation, or a force the controller held on "
        "purpose (a steady push: then the log has no contact to learn from)"
    ]


def test_the_kuka_yaw_written_wrapped_at_pi_converts_to_the_same_data(tmp_path):
    """C sits within 0.02 rad of -pi: a logger that wraps into [-pi, pi) writes it as +pi - e where the
    noise crosses. The same rotation, so the same dataset, with no 2 pi step."""
    raw = pd.read_csv(KUKA / "sensor_data.csv", dtype=str)  # the other columns byte for byte
    c = raw["C"].astype(float).to_numpy()
    wrapped = c + np.where(np.arange(len(c)) % 2 == 1, 2 * np.pi, 0.0)  # every other row at +pi
    raw["C"] = [repr(float(v)) for v in wrapped]
    raw.to_csv(tmp_path / "sensor_data.csv", index=False)
    a = read_episodes(_convert_kuka(tmp_path, name="a"))[0]
    b = read_episodes(_convert_kuka(tmp_path, tmp_path / "sensor_data.csv", name="b"))[0]
    assert np.abs(np.diff(wrapped)).max() > 6.2
    np.testing.assert_allclose(b.states, a.states, atol=1e-5)
    np.testing.assert_allclose(b.actions, a.actions, atol=1e-6)


def test_the_kuka_euler_angles_mapped_as_a_rotation_vector_are_refused_with_the_fix(tmp_path):
    """What a mapping could only say before the Euler block: A, B, C as a rotation vector (norm 3.557 rad)
    converted silently into another orientation, the wrench rotated with it to (20.1, 0.5, -14.6) N."""
    raw = yaml.safe_load((KUKA / "mapping.yaml").read_text())
    raw["orientation"] = {"rotvec": ["A", "B", "C"]}
    raw["target"]["orientation"] = {"rotvec": ["A", "B", "C"]}
    mp = tmp_path / "rotvec.yaml"
    mp.write_text(yaml.safe_dump(raw))
    with pytest.raises(DatasetInputError) as exc:
        convert([KUKA / "sensor_data.csv"], mp, tmp_path / "out", fps=10)
    msg = str(exc.value)
    assert "2 problem(s)" in msg
    assert (
        "episode sensor_data, row 0 (t=1677963752.663000 s), field 'orientation': stream 'rows': rotation "
        "vector norm 3.557 rad (726 row(s) above pi + 0.2), expected an axis * angle with the angle at most "
        "pi, as robots write it: if these are Euler angles, map them as {euler: [...], axes: ...} (e.g. "
        "axes: sxyz); a rotation vector unwrapped past pi: write it as a quaternion"
    ) in msg
    assert not (tmp_path / "out").exists()

"""`sensor_in_tool`: a wrench measured in an F/T sensor frame mounted on the tool is rotated into the base
and its torque moved to the EE origin (the lever-arm term), against hand-computed values (issue 27,
point 3)."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes

from .test_convert import write_mapping

# Three rows of a sensor reading f_S, tau_S (N, N m, sensor axes), and by hand, with the sensor turned
# 180 deg about the tool's x (R_ES = Rx(pi)) and its origin p = (0, 0, 0.1) m in the tool frame, the tool
# turned 90 deg about the base's z (R_BE = Rz(pi/2)):
#   f_E = R_ES f_S, tau_E = R_ES tau_S + p x f_E (about the EE origin), f_B = R_BE f_E, tau_B = R_BE tau_E.
SENSOR = np.array(
    [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # f_E (1, 0, 0), p x f_E = (0, 0.1, 0)
        [0.0, 0.0, 2.0, 0.3, 0.0, 0.0],  # f_E (0, 0, -2): parallel to p, no lever term; tau_E (0.3, 0, 0)
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],  # f_E (0, -1, 0), p x f_E = (0.1, 0, 0)
    ]
)
BASE = np.array(
    [
        [0.0, 1.0, 0.0, -0.1, 0.0, 0.0],
        [0.0, 0.0, -2.0, 0.0, 0.3, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.1, 0.0],
    ]
)
MOUNT = {"quaternion": [0.0, 1.0, 0.0, 0.0], "translation": [0.0, 0.0, 0.1]}


def _table(tmp_path, wrench: np.ndarray):
    n = len(wrench)
    cols = {f"w{i}": wrench[:, i] for i in range(6)}
    cols |= {"x": np.linspace(0, 0.01, n), "y": np.zeros(n), "z": np.zeros(n)}
    cols |= {"rx": np.zeros(n), "ry": np.zeros(n), "rz": np.full(n, np.pi / 2)}  # R_BE = Rz(pi/2)
    cols |= {f"v{i}": np.zeros(n) for i in range(6)} | {f"a{i}": np.zeros(n) for i in range(6)}
    path = tmp_path / "ep.csv"
    pd.DataFrame(cols).to_csv(path, index=False)
    return path


def _mapping(**over) -> dict:
    return {
        "fps": 10,
        "wrench": [f"w{i}" for i in range(6)],
        "position": ["x", "y", "z"],
        "orientation": {"rotvec": ["rx", "ry", "rz"]},
        "velocity": [f"v{i}" for i in range(6)],
        "action": [f"a{i}" for i in range(6)],
        "boundary": {"index": 1},
        "reference_quaternion": "identity",
        **over,
    }


def _sidecar(root) -> dict:
    return json.loads((root / "meta" / "seq2seq_episodes.jsonl").read_text().splitlines()[0])


def test_the_torque_gets_the_lever_arm_term_against_a_hand_computed_case(tmp_path):
    csv = _table(tmp_path, SENSOR)
    convert(
        [csv],
        write_mapping(tmp_path, _mapping(sensor_in_tool=MOUNT, wrench_frame="ft_sensor")),
        tmp_path / "o",
    )
    (ep,) = read_episodes(tmp_path / "o")
    np.testing.assert_allclose(ep.states[:, :6], BASE, atol=1e-6)
    side = _sidecar(tmp_path / "o")
    assert side["wrench_frame"] == "ft_sensor" and side["wrench_stored_in"] == "world"
    assert side["wrench_transform"] == (
        "the EE orientation * sensor_in_tool (torque about the EE origin: lever arm [0.0, 0.0, 0.1] m)"
    )


def test_the_lever_arm_is_taken_in_si_units_when_the_wrench_is_scaled(tmp_path):
    raw = SENSOR * np.repeat([1000.0, 1000.0], 3)  # mN and N mm
    csv = _table(tmp_path, raw)
    mp = _mapping(sensor_in_tool=MOUNT, scale={"force": 0.001, "torque": 0.001})
    convert([csv], write_mapping(tmp_path, mp), tmp_path / "o")
    (ep,) = read_episodes(tmp_path / "o")
    np.testing.assert_allclose(ep.states[:, :6], BASE, atol=1e-5)
    assert _sidecar(tmp_path / "o")["wrench_frame"] == "sensor"  # unnamed: the mount's sensor frame


def test_without_a_translation_the_torque_is_only_rotated(tmp_path):
    csv = _table(tmp_path, SENSOR)
    convert(
        [csv],
        write_mapping(tmp_path, _mapping(sensor_in_tool={"quaternion": MOUNT["quaternion"]})),
        tmp_path / "o",
    )
    (ep,) = read_episodes(tmp_path / "o")
    np.testing.assert_allclose(ep.states[:, :3], BASE[:, :3], atol=1e-6)
    np.testing.assert_allclose(ep.states[:, 3:6], [[0, 0, 0], [0, 0.3, 0], [0, 0, 0]], atol=1e-6)


def test_a_mount_with_a_wrench_declared_in_the_base_is_refused(tmp_path):
    csv = _table(tmp_path, SENSOR)
    with pytest.raises(
        DatasetInputError, match=re.escape("but sensor_in_tool places the sensor on the tool")
    ):
        convert(
            [csv],
            write_mapping(tmp_path, _mapping(sensor_in_tool=MOUNT, wrench_frame="world")),
            tmp_path / "o",
        )


@pytest.mark.parametrize(
    ("mount", "field"),
    [({"translation": [0, 0]}, "sensor_in_tool.translation"), ({"rpy": [0, 0, 0]}, "sensor_in_tool")],
)
def test_a_bad_mount_is_refused_naming_the_key(tmp_path, mount, field):
    csv = _table(tmp_path, SENSOR)
    with pytest.raises(DatasetInputError, match=re.escape(f"field '{field}'")):
        convert([csv], write_mapping(tmp_path, _mapping(sensor_in_tool=mount)), tmp_path / "o")

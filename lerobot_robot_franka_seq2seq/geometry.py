"""Frames and coordinates: franky's base-frame poses -> the dataset's pose coordinates, and back.

Quaternions are (w, x, y, z) here, as in dataset_tools.rotations; franky's Affine uses (x, y, z, w) and is
converted at the backend boundary only (backend.py). The pose coordinates are the dataset's
(x, y, z, rx, ry, rz): the position in the base frame and the rotation vector of R_ref^T R
(docs/dataset-format.md), so targets add up: target_{t+1} = target_t + a_t.
"""

from __future__ import annotations

import numpy as np

from dataset_tools.rotations import normalize, quat_mul, relative_rotvec, rotvec_to_quat


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) -> (3, 3) rotation matrix."""
    w, x, y, z = normalize(np.asarray(q, dtype=np.float64).reshape(4))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )  # (3, 3)


def pose_coordinates(position: np.ndarray, quaternion: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Base-frame pose -> (6,) dataset coordinates (x, y, z, rotation vector of R_ref^T R)."""
    rotvec = relative_rotvec(np.asarray(quaternion).reshape(1, 4), q_ref)[0]  # (3,)
    return np.concatenate([np.asarray(position, dtype=np.float64).reshape(3), rotvec])  # (6,)


def pose_from_coordinates(coords: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(6,) dataset coordinates -> base-frame position (3,) and quaternion (4,) w >= 0: q = q_ref * exp(r)."""
    c = np.asarray(coords, dtype=np.float64).reshape(6)
    q = quat_mul(normalize(np.asarray(q_ref, dtype=np.float64)), rotvec_to_quat(c[3:]))  # (4,)
    q = q if q[0] >= 0 else -q
    return c[:3].copy(), q


def tool_axis_angle(coords: np.ndarray) -> float:
    """Angle (rad) between the tool z axis of a pose in dataset coordinates and the reference's tool z axis.

    R_ref^T R = exp(r), so the angle is that between exp(r) e_z and e_z: the tilt, whatever the rotation
    about the tool axis."""
    R_rel = quat_to_mat(rotvec_to_quat(np.asarray(coords, dtype=np.float64)[3:6]))  # (3, 3)
    return float(np.arccos(np.clip(R_rel[2, 2], -1.0, 1.0)))


def wrench_to_base(
    wrench_sensor: np.ndarray,
    q_sensor_in_ee: np.ndarray,
    p_sensor_in_ee: np.ndarray,
    q_ee_in_base: np.ndarray,
) -> np.ndarray:
    """A wrench in the sensor frame (about the sensor origin) -> (6,) base frame, about the EE origin.

    f_E = R_ES f_S, tau_E = R_ES tau_S + p_ES x f_E (the lever arm), then both rotated by R_OE."""
    w = np.asarray(wrench_sensor, dtype=np.float64).reshape(6)
    R_ES = quat_to_mat(q_sensor_in_ee)  # (3, 3)
    R_OE = quat_to_mat(q_ee_in_base)  # (3, 3)
    f_E = R_ES @ w[:3]  # (3,)
    tau_E = R_ES @ w[3:] + np.cross(np.asarray(p_sensor_in_ee, dtype=np.float64).reshape(3), f_E)  # (3,)
    return np.concatenate([R_OE @ f_E, R_OE @ tau_E])  # (6,)

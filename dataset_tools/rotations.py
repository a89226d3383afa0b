"""Quaternion -> rotation vector, the project's orientation coordinates (see `schema`).

Quaternions are (w, x, y, z), Hamilton convention, unit norm (normalised here). The orientation stored is
the rotation vector of R_ref^T R, i.e. of the quaternion conj(q_ref) * q.

Letters: N = number of rotations.
"""

from __future__ import annotations

import numpy as np


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)  # (N, 4)
    n = np.linalg.norm(q, axis=-1, keepdims=True)  # (N, 1)
    if np.any(n < 1e-12):
        raise ValueError("zero-norm quaternion: expected unit quaternions (w, x, y, z)")
    return q / n


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)  # (N, 4)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (rotation b first, then a)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )  # (N, 4)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz -> (N, 3) rotation vectors, angle in [0, pi]."""
    q = normalize(q)  # (N, 4)
    q = np.where(q[..., :1] < 0, -q, q)  # q and -q are the same rotation: take w >= 0, angle <= pi
    w = q[..., 0]  # (N,)
    v = q[..., 1:]  # (N, 3)
    s = np.linalg.norm(v, axis=-1)  # (N,) = sin(angle / 2)
    angle = 2.0 * np.arctan2(s, w)  # (N,)
    small = s < 1e-7
    # angle / s -> 2 / w (1 + s^2 / (3 w^2)) as s -> 0 (series of 2 atan(s/w) / s); avoids 0 / 0
    w_small = np.where(small, w, 1.0)  # w ~ 1 where s ~ 0; elsewhere unused (and may be 0 at angle = pi)
    scale = np.where(
        small, 2.0 / w_small * (1.0 + s**2 / (3.0 * w_small**2)), angle / np.where(small, 1.0, s)
    )
    return v * scale[..., None]  # (N, 3)


def rotvec_to_quat(r: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors -> (N, 4) wxyz."""
    r = np.asarray(r, dtype=np.float64)  # (N, 3)
    angle = np.linalg.norm(r, axis=-1)  # (N,)
    small = angle < 1e-7
    half_sinc = np.where(small, 0.5 - angle**2 / 48.0, np.sin(angle / 2) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(angle / 2)[..., None], r * half_sinc[..., None]], axis=-1)  # (N, 4)


def relative_rotvec(q: np.ndarray, q_ref: np.ndarray | None = None) -> np.ndarray:
    """Rotation vector of R_ref^T R for quaternions q (N, 4) and one reference q_ref (4,), wxyz."""
    q = normalize(q)  # (N, 4)
    if q_ref is None:
        return quat_to_rotvec(q)
    qr = normalize(np.asarray(q_ref, dtype=np.float64).reshape(1, 4))  # (1, 4)
    return quat_to_rotvec(quat_mul(quat_conj(qr), q))  # (N, 3)

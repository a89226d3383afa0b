from __future__ import annotations

import numpy as np

from dataset_tools.rotations import quat_mul, quat_to_rotvec, relative_rotvec, rotvec_to_quat


def test_known_rotations():
    s = np.sqrt(0.5)
    q = np.array([[1, 0, 0, 0], [s, s, 0, 0], [0, 0, 0, 1], [s, 0, -s, 0]])  # id, 90 x, 180 z, -90 y
    r = quat_to_rotvec(q)
    np.testing.assert_allclose(
        r, [[0, 0, 0], [np.pi / 2, 0, 0], [0, 0, np.pi], [0, -np.pi / 2, 0]], atol=1e-12
    )


def test_sign_and_norm_invariance():
    rng = np.random.default_rng(0)
    r = rng.normal(size=(100, 3))
    r *= (rng.uniform(0, np.pi - 1e-3, size=100) / np.linalg.norm(r, axis=1))[:, None]
    q = rotvec_to_quat(r)
    np.testing.assert_allclose(quat_to_rotvec(q), r, atol=1e-10)
    np.testing.assert_allclose(quat_to_rotvec(-3.0 * q), r, atol=1e-10)  # -q, unnormalised: same rotation


def test_small_angles_are_accurate():
    r = np.array([[1e-9, -2e-9, 3e-10], [1e-5, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(quat_to_rotvec(rotvec_to_quat(r)), r, rtol=1e-9, atol=1e-18)


def test_relative_to_reference():
    rng = np.random.default_rng(1)
    q_ref = rotvec_to_quat(np.array([[0.3, -0.2, 2.5]]))[0]
    r_rel = rng.normal(scale=0.2, size=(10, 3))
    q = quat_mul(q_ref[None], rotvec_to_quat(r_rel))  # R = R_ref R_rel
    np.testing.assert_allclose(relative_rotvec(q, q_ref), r_rel, atol=1e-10)
    np.testing.assert_allclose(relative_rotvec(q_ref[None], q_ref), np.zeros((1, 3)), atol=1e-12)

"""An Euler-angle orientation block (`orientation: {euler: [a, b, c], axes: sxyz|rzyx|..., degrees: ...}`)
converts to the same rotation-vector pose as a quaternion would, against rotations built here by hand from
elementary rotations; bad blocks are refused, every problem at once (issue 27, the corpus: a KUKA log
writes its orientation as Euler angles)."""

from __future__ import annotations

import numpy as np
import pytest

from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes

from .test_convert import write_mapping
from .test_convert_time import rtde_log, rtde_mapping

EULER = ["ea", "eb", "ec"]


def rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rodrigues(r: np.ndarray) -> np.ndarray:
    """(3,) rotation vector -> (3, 3) matrix, I + sin(t) K + (1 - cos(t)) K^2."""
    t = float(np.linalg.norm(r))
    if t < 1e-12:
        return np.eye(3)
    x, y, z = r / t
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def _convert_euler(tmp_path, angles: np.ndarray, block: dict, **over):
    """A 10 Hz log whose orientation columns are `angles` (N, 3), mapped with the Euler `block`; the
    stored rotation vectors (N, 3), relative to the identity so that they are the world orientation."""
    df = rtde_log(hz=10.0, duration=(len(angles) - 1) / 10.0)
    df["ea"], df["eb"], df["ec"] = angles.T
    df.to_csv(tmp_path / "log.csv", index=False)
    m = rtde_mapping(
        orientation={"euler": EULER, **block}, reference_quaternion="identity", boundary={"index": 2}, **over
    )
    convert([tmp_path / "log.csv"], write_mapping(tmp_path, m), tmp_path / "out")
    (ep,) = read_episodes(tmp_path / "out")
    return ep.states[:, 9:12].astype(np.float64)


def _angles(n: int, scale: float) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return scale * np.stack([0.3 + 0.2 * s, -0.4 + 0.3 * s**2, 0.5 - 0.6 * s], 1)  # (N, 3)


@pytest.mark.parametrize(
    ("axes", "degrees", "matrix"),
    [
        # static (extrinsic) x, y, z: roll about x first, then pitch about the fixed y, then yaw about z
        ("sxyz", False, lambda a, b, c: rz(c) @ ry(b) @ rx(a)),
        # rotating (intrinsic) z, y', x'': KUKA's A, B, C, logged in degrees
        ("rzyx", True, lambda a, b, c: rz(a) @ ry(b) @ rx(c)),
        # a static convention read the other way round is another rotation
        ("szyx", False, lambda a, b, c: rx(c) @ ry(b) @ rz(a)),
        # proper Euler angles, rotating z, x', z''
        ("rzxz", True, lambda a, b, c: rz(a) @ rx(b) @ rz(c)),
    ],
)
def test_euler_angles_convert_to_the_hand_computed_rotation(tmp_path, axes, degrees, matrix):
    angles = _angles(12, 180 / np.pi if degrees else 1.0)
    block = {"axes": axes, "degrees": True} if degrees else {"axes": axes}
    rot = _convert_euler(tmp_path, angles, block)  # was: refused, `euler` is not an orientation block
    rad = np.deg2rad(angles) if degrees else angles
    for r, (a, b, c) in zip(rot, rad, strict=True):
        np.testing.assert_allclose(rodrigues(r), matrix(a, b, c), atol=2e-6)


def test_euler_angles_at_and_next_to_gimbal_lock_give_one_continuous_rotation(tmp_path):
    """At pitch pi/2 (sxyz) only c - a matters: a log (a converter's as_euler) may split it between a and
    c any way from one row to the next. The rotation, and so the stored pose, must not jump."""
    a = np.array([0.0, -2.5, 1.0, 2.8, -1.2, 0.4, 3.0, -3.0])
    b = np.pi / 2 - np.array([0.0, 1e-7, 0.0, 1e-9, 0.0, 1e-7, 0.0, 0.0])
    angles = np.stack([a, b, a + 0.3], 1)  # (8, 3): Euler angles that jump by up to 6 rad
    rot = _convert_euler(tmp_path, angles, {"axes": "sxyz"})
    want = rz(0.3) @ ry(np.pi / 2)
    for r in rot:
        np.testing.assert_allclose(rodrigues(r), want, atol=1e-5)
    assert np.abs(np.diff(rot, axis=0)).max() < 1e-5


def test_euler_angles_wrapping_at_pi_are_one_continuous_rotation(tmp_path):
    """A yaw near -pi logged wrapped to +pi (what an atan2 writes when the noise crosses pi): the same
    rotation, so the stored pose (relative to the first pose, the default) stays near 0."""
    n = 20
    yaw = -np.pi + 0.01 * np.sin(np.linspace(0, 4 * np.pi, n))  # crosses -pi
    yaw = np.where(yaw < -np.pi, yaw + 2 * np.pi, yaw)  # as logged: in [-pi, pi)
    angles = np.stack([np.full(n, 1.58), np.full(n, 0.63), yaw], 1)  # (N, 3): the KUKA log's pose
    df = rtde_log(hz=10.0, duration=(n - 1) / 10.0)
    df["ea"], df["eb"], df["ec"] = angles.T
    df.to_csv(tmp_path / "log.csv", index=False)
    m = rtde_mapping(orientation={"euler": EULER, "axes": "sxyz"}, boundary={"index": 2})
    convert([tmp_path / "log.csv"], write_mapping(tmp_path, m), tmp_path / "out")
    (ep,) = read_episodes(tmp_path / "out")
    rot = ep.states[:, 9:12]
    assert np.abs(np.diff(angles[:, 2])).max() > 6.0  # the log's own 2 pi jumps
    assert np.abs(np.diff(rot, axis=0)).max() < 0.03 and np.linalg.norm(rot, axis=1).max() < 0.03


def test_euler_degrees_read_as_radians_are_refused_with_the_fix(tmp_path):
    angles = _angles(12, 180 / np.pi)  # degrees, mapped without `degrees: true`
    with pytest.raises(DatasetInputError) as e:
        _convert_euler(tmp_path, angles, {"axes": "rzyx"})
    assert (
        "episode log, row 0, field 'orientation': Euler angle 28.6479 rad (12 row(s) beyond 2 pi), "
        "expected radians within [-2 pi, 2 pi]: if the log is in degrees, set `degrees: true` in this "
        "orientation block"
    ) in str(e.value)
    assert not (tmp_path / "out").exists()


def test_bad_euler_blocks_are_refused_every_problem_at_once(tmp_path):
    m = rtde_mapping(
        orientation={"euler": EULER, "axes": "xyz", "degrees": "yes", "order": "xyzw"},
        target={"position": ["x", "y", "z"], "orientation": {"euler": EULER}},
    )
    del m["action"]
    m2 = rtde_mapping(orientation={"rotvec": ["rx", "ry", "rz"], "axes": "sxyz"})
    rtde_log(hz=10.0, duration=1.0).to_csv(tmp_path / "log.csv", index=False)
    with pytest.raises(DatasetInputError) as e:
        convert([tmp_path / "log.csv"], write_mapping(tmp_path, m), tmp_path / "out")
    msg = str(e.value)
    assert "4 problem(s)" in msg
    how = (
        "expected 's' (static axes: extrinsic) or 'r' (rotating axes: intrinsic) then the three axes in the "
        "order of the angles, none twice in a row, e.g. sxyz (roll, pitch, yaw about fixed x, y, z: ROS tf's "
        "default), rzyx (about z, then the new y, then the new x: KUKA's A, B, C) or rzxz; scipy's 'xyz' is "
        "sxyz, its 'ZYX' rzyx"
    )
    assert f"field 'orientation.axes': 'xyz', {how}" in msg
    assert f"field 'target.orientation.axes': missing: an Euler block needs its convention; {how}" in msg
    assert (
        "field 'orientation.degrees': 'yes', expected true (the angles are in degrees) or false (radians, "
        "the default)"
    ) in msg
    assert (
        "field 'orientation.order': 'xyzw' given with Euler angles, expected no order (it is a quaternion's)"
    ) in msg
    with pytest.raises(DatasetInputError) as e:
        convert([tmp_path / "log.csv"], write_mapping(tmp_path, m2, "m2.yaml"), tmp_path / "out")
    assert (
        "field 'orientation.axes': 'sxyz' given with a rotvec, expected no axes (it is an Euler block's)"
    ) in str(e.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "block",
    [
        {"euler": EULER, "rotvec": ["rx", "ry", "rz"], "axes": "sxyz"},  # two kinds
        {"angles": EULER, "axes": "sxyz"},  # an unknown key
    ],
)
def test_an_orientation_block_of_no_known_kind_lists_the_three_kinds(tmp_path, block):
    rtde_log(hz=10.0, duration=1.0).to_csv(tmp_path / "log.csv", index=False)
    with pytest.raises(DatasetInputError) as e:
        convert(
            [tmp_path / "log.csv"], write_mapping(tmp_path, rtde_mapping(orientation=block)), tmp_path / "o"
        )
    assert (
        "expected {quaternion: [4 refs][, order: wxyz|xyzw]}, {rotvec: [3 refs]} or "
        "{euler: [3 refs], axes: sxyz|rzyx|...[, degrees: true]}"
    ) in str(e.value)

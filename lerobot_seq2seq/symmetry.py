"""Planar symmetry augmentation (issue 26, lever 3): a rigid transform of the whole scene about the world's
vertical axis gives another physically valid demonstration.

Rotate a recorded episode's world by `dyaw` about the vertical through its start position and shift it by
(`dx`, `dy`): the object, the robot's path and everything it felt move together, so the relative geometry
of the contact, the part that carries the hidden pose, is unchanged. Every quantity of a frame
(`dataset_tools.schema`) maps as follows (R = rotation by dyaw about world z, c = the episode's start
position in x-y, d = (dx, dy, 0)):

| quantity                                      | frame       | maps to                                    |
|-----------------------------------------------|-------------|--------------------------------------------|
| position p (m)                                | world       | c + R (p - c) + d                          |
| orientation r (rad, rotvec of R_ref^T R)      | R_ref       | log(exp(dyaw u) exp(r)), u = R_ref^T e_z   |
| force, torque, linear and angular velocity    | world       | R v                                        |
| action a_t (target displacement)              | target pose | g(target_{t+1}) - g(target_t)              |
| via-point p_m (target relative to the start)  | target pose | g(start + p_m) - g(start)                  |
| hidden pose (x, y, yaw)                       | world       | (c + R ((x, y) - c) + d, yaw + dyaw)       |

g is the pose map of the first two rows; u is the world's vertical in the reference tool frame
(`up_in_reference`, (0, 0, -1) for a tool pointing down, as in both simulated tasks). Gravity is along the
vertical, so it is invariant. The torque is about the F/T sensor's origin, which moves with the tool, so it
rotates like any world vector.

Where it stops being valid, measured by replaying transformed expert episodes in the simulator
(tests/policy/test_symmetry.py; four episodes per cell, the robot first servoed to the transformed start):

| task    | shift (dx, dy) | turn dyaw | replayed episode (median path error to the transformed recording) |
|---------|----------------|-----------|-------------------------------------------------------------------|
| snap-on | <= 20 mm       | <= 30 deg | mounts 4 / 4 (0.1-0.8 mm)                                         |
| snap-on | 50 mm          | 0         | 2 / 4: the arm's reach and joint configuration do not transform   |
| door    | <= 50 mm       | 0         | opens 4 / 4 (0.1-0.35 mm)                                         |
| door    | 0              | 1-6 deg   | the hinge opens ~0.0045 rad less per degree of +dyaw (the arm is  |
|         |                |           | not symmetric): an episode that ended just past the threshold     |
|         |                |           | then fails (3 / 4 at 2-6 deg)                                     |

Both tasks' robots start at one fixed pose, on a real cell too, so a transformed demonstration starts where
no test episode does: with the start-relative encoder features (`encoder_features`) a shift changes only
the absolute pose channels, and a turn also turns the exploration's own motion, which is the same in every
recorded episode. The workspace and the object's reset range are not enforced here.

Letters: E = episodes (or a batch), T = time steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dataset_tools import schema
from dataset_tools.rotations import quat_mul, quat_to_rotvec, rotvec_to_quat

DOWN_TOOL_UP: tuple[float, float, float] = (0.0, 0.0, -1.0)  # world +z in a tool frame pointing down


@dataclass(frozen=True)
class PlanarTransforms:
    """One rigid planar transform per episode: shifts dx, dy (E,) in m, rotations dyaw (E,) in rad about
    world z through each episode's start position."""

    dx: np.ndarray
    dy: np.ndarray
    dyaw: np.ndarray

    @classmethod
    def sample(cls, n: int, ranges: tuple[float, float, float], rng: np.random.Generator) -> PlanarTransforms:
        """n transforms drawn uniformly in [-range, range] per component (m, m, rad)."""
        dx, dy, dyaw = (rng.uniform(-r, r, n) if r > 0 else np.zeros(n) for r in ranges)
        return cls(dx, dy, dyaw)

    @property
    def size(self) -> int:
        return len(self.dyaw)


def _rot_z(v: np.ndarray, dyaw: np.ndarray) -> np.ndarray:
    """Vectors (E, T, 3) rotated by dyaw (E,) about z."""
    c, s = np.cos(dyaw)[:, None], np.sin(dyaw)[:, None]  # (E, 1)
    x, y = v[..., 0], v[..., 1]  # (E, T)
    return np.stack([c * x - s * y, s * x + c * y, v[..., 2]], axis=-1)  # (E, T, 3)


def transform_poses(
    poses: np.ndarray, pivot: np.ndarray, tf: PlanarTransforms, up: tuple[float, float, float] = DOWN_TOOL_UP
) -> np.ndarray:
    """Poses (E, T, 6) (position m, rotation vector rad of R_ref^T R) under the transforms, each rotating
    about its episode's pivot (E, 2) (x, y, m)."""
    p = np.asarray(poses, dtype=np.float64)
    c = np.concatenate([pivot, np.zeros((len(pivot), 1))], axis=-1)[:, None]  # (E, 1, 3)
    d = np.stack([tf.dx, tf.dy, np.zeros(tf.size)], axis=-1)[:, None]  # (E, 1, 3)
    pos = c + _rot_z(p[..., :3] - c, tf.dyaw) + d  # (E, T, 3)
    # exp(dyaw u) on the left: R_ref^T Rz(dyaw) R = exp(dyaw u) R_ref^T R, u = R_ref^T e_z
    axis = np.asarray(up, dtype=np.float64)  # (3,)
    q_turn = rotvec_to_quat(tf.dyaw[:, None] * axis)[:, None]  # (E, 1, 4)
    rot = quat_to_rotvec(quat_mul(q_turn, rotvec_to_quat(p[..., 3:])))  # (E, T, 3)
    return np.concatenate([pos, rot], axis=-1)  # (E, T, 6)


def transform_states(
    states: np.ndarray, tf: PlanarTransforms, up: tuple[float, float, float] = DOWN_TOOL_UP
) -> np.ndarray:
    """observation.state (E, T, 18), physical units, under the transforms (pivot: each episode's first
    position)."""
    s = np.asarray(states, dtype=np.float64)
    pivot = s[:, 0, 6:8]  # (E, 2) the start position
    w, pose, vel = s[..., schema.WRENCH_SLICE], s[..., schema.POSE_SLICE], s[..., schema.VELOCITY_SLICE]
    parts = [
        _rot_z(w[..., :3], tf.dyaw),  # force
        _rot_z(w[..., 3:], tf.dyaw),  # torque
        transform_poses(pose, pivot, tf, up),
        _rot_z(vel[..., :3], tf.dyaw),  # linear velocity
        _rot_z(vel[..., 3:], tf.dyaw),  # angular velocity
    ]
    return np.concatenate(parts, axis=-1)  # (E, T, 18)


def transform_relative(
    relative: np.ndarray,
    start: np.ndarray,
    tf: PlanarTransforms,
    up: tuple[float, float, float] = DOWN_TOOL_UP,
) -> np.ndarray:
    """Target poses relative to each episode's start pose (E, T, 6) (the via-points p_m; cumulated actions)
    under the transforms: g(start + p) - g(start), start (E, 6)."""
    start = np.asarray(start, dtype=np.float64)
    pivot = start[:, :2]
    absolute = transform_poses(start[:, None] + relative, pivot, tf, up)  # (E, T, 6)
    return absolute - transform_poses(start[:, None], pivot, tf, up)  # (E, T, 6)


def transform_actions(
    actions: np.ndarray,
    start: np.ndarray,
    tf: PlanarTransforms,
    up: tuple[float, float, float] = DOWN_TOOL_UP,
) -> np.ndarray:
    """Actions (E, T, 6), target displacements from the start pose (E, 6), under the transforms: the
    differences of the transformed target poses (zero actions stay zero)."""
    a = np.asarray(actions, dtype=np.float64)
    targets = np.concatenate([np.zeros_like(a[:, :1]), np.cumsum(a, axis=1)], axis=1)  # (E, T + 1, 6)
    return np.diff(transform_relative(targets, start, tf, up), axis=1)  # (E, T, 6)


def transform_hidden(hidden: np.ndarray, pivot: np.ndarray, tf: PlanarTransforms) -> np.ndarray:
    """Hidden object poses (E, 3) (x m, y m, yaw rad, world) under the transforms about pivots (E, 2)."""
    h = np.asarray(hidden, dtype=np.float64)
    xy = (
        pivot[:, None]
        + _rot_z(
            np.concatenate([h[:, None, :2] - pivot[:, None], np.zeros((len(h), 1, 1))], axis=-1), tf.dyaw
        )[..., :2]
    )  # (E, 1, 2)
    xy = xy[:, 0] + np.stack([tf.dx, tf.dy], axis=-1)  # (E, 2)
    return np.concatenate([xy, (h[:, 2] + tf.dyaw)[:, None]], axis=-1)  # (E, 3)

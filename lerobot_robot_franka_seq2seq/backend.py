"""What the robot class needs from an arm, and its franky-control implementation.

`Backend` is the interface; `FrankyBackend` drives a Franka (or franky-sim, the libfranka-protocol
simulator) through franky-control 2.0's `CartesianImpedanceTrackingMotion`, which keeps one Cartesian
impedance controller alive at 1 kHz inside libfranka's loop and reads the latest target every cycle.
Quaternions cross this boundary as (w, x, y, z); franky's (x, y, z, w) stays inside this file.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from lerobot_robot_franka_seq2seq.config_franka_seq2seq import FrankaSeq2SeqConfig

if TYPE_CHECKING:
    import franky

logger = logging.getLogger(__name__)

FRANKA_EXTRA_HINT = (
    "franky-control is not installed: install the Franka extra, `pip install -e '.[franka]'` "
    "(franky-control>=2,<3), or use a fake backend"
)


@dataclass(frozen=True)
class RawState:
    """One reading of the arm, base frame: EE position (3,) m, EE quaternion (4,) (w, x, y, z), EE twist
    (6,) (vx vy vz m/s, wx wy wz rad/s), libfranka's external wrench estimate O_F_ext_hat_K (6,) N / N m
    (acting on the stiffness frame K = EE by default), and whether a motion is running."""

    position: np.ndarray
    quaternion: np.ndarray
    twist: np.ndarray
    franka_wrench: np.ndarray
    in_control: bool


class Backend(Protocol):
    """An arm under streamed Cartesian impedance control."""

    def connect(self) -> None: ...

    def close(self) -> None: ...

    def read(self) -> RawState: ...

    def has_errors(self) -> bool: ...

    def recover(self) -> None:
        """libfranka's automatic error recovery (after a reflex)."""

    def start_tracking(self) -> None:
        """Start the impedance tracker with its target at the current pose."""

    def start_guiding(self) -> None:
        """Zero stiffness (the arm floats, gravity compensated): an expert moves it by hand."""

    def set_target(self, position: np.ndarray, quaternion: np.ndarray) -> None: ...

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        """A point-to-point motion to a base-frame pose, blocking until it is reached."""

    def stop(self) -> str | None:
        """Stop any motion and wait until it has ended; the error that ended it early, if any."""

    @property
    def is_tracking(self) -> bool: ...

    def motion_error(self) -> str | None:
        """Why a tracking motion ended without stop() (a reflex, a franky reaction), None if it did not."""


class FrankyBackend:
    """A Franka through franky-control (or franky-sim at 127.0.0.1)."""

    def __init__(self, config: FrankaSeq2SeqConfig) -> None:
        self.config = config
        self._robot: Any = None
        self._motion: Any = None
        self._tracking = False

    @staticmethod
    def _franky() -> Any:
        # Lazy: franky-control is the optional `franka` extra; nothing else in the package needs it.
        try:
            import franky
        except ImportError as exc:
            raise ImportError(FRANKA_EXTRA_HINT) from exc
        return franky

    def connect(self) -> None:
        fr = self._franky()
        c = self.config
        rt = fr.RealtimeConfig.Enforce if c.realtime == "enforce" else fr.RealtimeConfig.Ignore
        try:
            self._robot = fr.Robot(c.robot_ip, realtime_config=rt)
        except Exception as exc:
            raise ConnectionError(
                f"could not connect to the Franka at {c.robot_ip} ({exc}): expected FCI enabled in Desk, "
                "the brakes open, and a real-time kernel (or --robot.realtime=ignore for a simulator)"
            ) from exc
        self._robot.relative_dynamics_factor = c.relative_dynamics_factor
        s = c.safety
        self._robot.set_collision_behavior(
            [s.collision_torque_threshold] * 7, [s.collision_force_threshold] * 6
        )

    def close(self) -> None:
        if self._robot is not None:
            self.stop()
        self._robot = None

    def _require(self) -> Any:
        if self._robot is None:
            raise ConnectionError("the franky backend is not connected: call connect() first")
        return self._robot

    def read(self) -> RawState:
        r = self._require()
        cart = r.current_cartesian_state
        pose = cart.pose.end_effector_pose
        xyzw = np.asarray(pose.quaternion, dtype=np.float64).reshape(4)
        twist = cart.velocity.end_effector_twist
        return RawState(
            position=np.asarray(pose.translation, dtype=np.float64).reshape(3).copy(),
            quaternion=np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]]),
            twist=np.concatenate([np.asarray(twist.linear), np.asarray(twist.angular)]).astype(np.float64),
            franka_wrench=np.asarray(r.state.O_F_ext_hat_K, dtype=np.float64).reshape(6).copy(),
            in_control=bool(r.is_in_control),
        )

    def has_errors(self) -> bool:
        return bool(self._require().has_errors)

    def recover(self) -> None:
        self._require().recover_from_errors()

    def _affine(self, position: np.ndarray, quaternion: np.ndarray) -> franky.Affine:
        fr = self._franky()
        w, x, y, z = np.asarray(quaternion, dtype=np.float64)
        return fr.Affine(np.asarray(position, dtype=np.float64), np.array([x, y, z, w]))

    def start_tracking(self) -> None:
        self._start(self.config.translational_stiffness, self.config.rotational_stiffness)

    def start_guiding(self) -> None:
        # Zero Cartesian stiffness: libfranka still compensates gravity, and the force reaction stays armed.
        # (libfranka's own guiding mode, the buttons at the flange, needs no motion running; this one keeps
        # the same controller as deployment, so the same limits and the same state apply.)
        self._start(0.0, 0.0)

    def _start(self, translational_stiffness: float, rotational_stiffness: float) -> None:
        fr = self._franky()
        r = self._require()
        c = self.config
        motion = fr.CartesianImpedanceTrackingMotion(
            translational_stiffness=translational_stiffness, rotational_stiffness=rotational_stiffness
        )
        motion.set_reference(fr.CartesianReference(target=r.current_pose.end_effector_pose))
        # The force limit inside the 1 kHz loop: |O_F_ext_hat_K[:3]|^2 > force_stop_n^2 -> torque stop.
        m = fr.Measure
        f2 = m.FORCE_X * m.FORCE_X + m.FORCE_Y * m.FORCE_Y + m.FORCE_Z * m.FORCE_Z
        motion.add_reaction(fr.TorqueReaction(f2 > c.safety.force_stop_n**2, fr.TorqueStopMotion()))
        r.move(motion, asynchronous=True)
        self._motion, self._tracking = motion, True

    def set_target(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        if self._motion is None or not self._tracking:
            raise RuntimeError("set_target without a running tracker: call start_tracking() first")
        fr = self._franky()
        self._motion.set_reference(fr.CartesianReference(target=self._affine(position, quaternion)))

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        fr = self._franky()
        r = self._require()
        self.stop()
        # Blocking; franky plans a time-optimal path under the robot's limits x relative_dynamics_factor.
        r.move(fr.CartesianMotion(self._affine(position, quaternion)))

    def stop(self) -> str | None:
        fr = self._franky()
        r = self._robot
        self._tracking, self._motion = False, None
        if r is None:
            return None
        if r.is_in_control:
            r.move(fr.TorqueStopMotion(), asynchronous=True)
        try:
            r.join_motion(timeout=5.0)
        except fr.ControlException as exc:
            if "preempted" not in str(exc).lower():
                return str(exc)
        return None

    @property
    def is_tracking(self) -> bool:
        return self._tracking

    def motion_error(self) -> str | None:
        r = self._robot
        if r is None or not self._tracking or r.is_in_control:
            return None
        fr = self._franky()
        self._tracking, self._motion = False, None
        try:
            r.join_motion(timeout=1.0)
        except fr.ControlException as exc:
            return str(exc)
        return "the tracking motion ended (a franky reaction, e.g. the force stop, replaced it)"

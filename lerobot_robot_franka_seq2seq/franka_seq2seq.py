"""`FrankaSeq2Seq`: a LeRobot 0.7.1 `Robot` for a Franka with the lerobot-seq2seq observation and action.

| observation (18 floats, `observation.state` in a dataset) | unit  | frame                                 |
|-----------------------------------------------------------|-------|---------------------------------------|
| fx fy fz / tx ty tz: external wrench on the tool           | N, N m | base (the dataset's world)           |
| x y z: EE position                                        | m     | base                                  |
| rx ry rz: rotation vector of R_ref^T R_ee                 | rad   | relative to R_ref                     |
| vx vy vz / wx wy wz: EE twist                             | m/s, rad/s | base                             |

| action (6 floats)      | unit   | meaning                                                 |
|------------------------|--------|---------------------------------------------------------|
| dx dy dz drx dry drz   | m, rad | target_{t+1} = target_t + a_t, in the coordinates above |

The names come from dataset_tools.schema (STATE_NAMES, ACTION_NAMES) with LeRobot's suffix added
(`OBS_KEYS`, `ACTION_KEYS`: "fx.pos", ..., "vx.vel", ...; "dx.pos", ...): LeRobot 0.7.1's lerobot-rollout
keeps only the float features of a real robot whose names end in ".pos" or ".vel" (lerobot/rollout/
context.py) and drops the rest without a word. LeRobot has no force feature type yet (#4469), so the
wrench carries ".pos" too. A dataset LeRobot records from this robot therefore has `observation.state`
(18,) and `action` (6,) in the dataset's order and units, named with the suffixes (`schema_name` strips
them); seq2seq-franka-record writes the schema's own names. Every step: send_action checks the
action (per-step bound), moves the target, checks it (workspace box, orientation cone) and only then
streams it; get_observation checks the measured wrench and speed. Any violation stops the arm first and
then raises SafetyLimitError; the robot then refuses to move until `recover()`. With `dry_run` nothing is
ever started: observations are read, targets are checked and logged (`dry_run_targets`).
"""

from __future__ import annotations

import logging
import time
from functools import cached_property
from typing import Final

import numpy as np
from lerobot.robots.robot import Robot

from dataset_tools import schema
from lerobot_robot_franka_seq2seq import safety
from lerobot_robot_franka_seq2seq.backend import Backend, FrankyBackend, RawState
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import ROBOT_TYPE, FrankaSeq2SeqConfig
from lerobot_robot_franka_seq2seq.geometry import pose_coordinates, pose_from_coordinates
from lerobot_robot_franka_seq2seq.safety import SafetyLimitError
from lerobot_robot_franka_seq2seq.wrench import WrenchSource, make_wrench_source

logger = logging.getLogger(__name__)

_SUFFIX: Final = tuple(
    ".vel" if i in range(schema.VELOCITY_SLICE.start, schema.VELOCITY_SLICE.stop) else ".pos"
    for i in range(schema.STATE_DIM)
)
OBS_KEYS: Final[tuple[str, ...]] = tuple(n + x for n, x in zip(schema.STATE_NAMES, _SUFFIX, strict=True))
ACTION_KEYS: Final[tuple[str, ...]] = tuple(n + ".pos" for n in schema.ACTION_NAMES)


def schema_name(key: str) -> str:
    """The schema's name of a LeRobot feature key of this robot: "fx.pos" -> "fx"."""
    return key.removesuffix(".pos").removesuffix(".vel")


class RobotStoppedError(RuntimeError):
    """The robot was stopped (a safety limit, a reflex, a reaction) and needs `recover()` to move again."""


class FrankaSeq2Seq(Robot):
    config_class = FrankaSeq2SeqConfig
    name = ROBOT_TYPE

    def __init__(
        self,
        config: FrankaSeq2SeqConfig,
        backend: Backend | None = None,
        wrench_source: WrenchSource | None = None,
    ) -> None:
        super().__init__(config)
        self.config = config
        self.backend: Backend = backend if backend is not None else FrankyBackend(config)
        self.wrench_source: WrenchSource = (
            wrench_source if wrench_source is not None else make_wrench_source(config.wrench)
        )
        self._connected = False
        self._guiding = False
        self._stopped_reason: str | None = None
        self.q_ref = np.array([1.0, 0.0, 0.0, 0.0])  # (4,) R_ref, set at connect
        self.target = np.zeros(schema.ACTION_DIM)  # (6,) target pose in dataset coordinates
        self.dry_run_targets: list[np.ndarray] = []

    # ── LeRobot contract ───────────────────────────────────────────────────────────────────────────────
    @cached_property
    def observation_features(self) -> dict[str, type]:
        return dict.fromkeys(OBS_KEYS, float)

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ACTION_KEYS, float)

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True  # nothing to calibrate: franky reports calibrated joint states

    def calibrate(self) -> None:
        return None

    def configure(self) -> None:
        return None  # collision thresholds are set at connect (FrankyBackend.connect)

    def connect(self, calibrate: bool = True) -> None:
        if self._connected:
            raise RuntimeError(f"{self} is already connected")
        self.backend.connect()
        if self.backend.has_errors():
            if not self.config.auto_recover:
                self.backend.close()
                raise RobotStoppedError(
                    "the robot reports errors at connect (a reflex or a safety stop), expected none: clear "
                    "them in Desk, or pass --robot.auto_recover=true to call recover_from_errors"
                )
            logger.warning("robot errors at connect: recover_from_errors (auto_recover=true)")
            self.backend.recover()
        self.wrench_source.open()
        if self.config.home_position is not None:
            self.home()
        first = self.backend.read()
        if self.config.reference_quaternion is not None:
            self.q_ref = np.asarray(self.config.reference_quaternion, dtype=np.float64)
        else:
            self.q_ref = first.quaternion.copy()
            logger.info(
                "R_ref = the EE orientation at connect, (w, x, y, z) %s", np.round(self.q_ref, 6).tolist()
            )
        self._connected = True
        self._stopped_reason = None
        self.start_episode()

    def start_episode(self) -> None:
        """Hold the arm (start tracking at the measured pose; not in dry run), tare the wrench at rest, set
        the target to the measured pose. Ends guiding."""
        self._require_connected()
        if self._guiding:
            self.backend.stop()
            self._guiding = False
        if not self.config.dry_run and not self.backend.is_tracking:
            self.backend.start_tracking()
        states = [self.backend.read() for _ in range(self.config.wrench.tare_samples)]
        self.wrench_source.tare(states)
        self.target = pose_coordinates(states[-1].position, states[-1].quaternion, self.q_ref)
        self.dry_run_targets = []

    def home(self) -> None:
        """Move to the configured home pose (blocking), then hold it; logged only in dry run."""
        c = self.config
        if c.home_position is None:
            raise ValueError("no home pose: set --robot.home_position (m, base frame) first")
        position = np.asarray(c.home_position, dtype=np.float64)
        quaternion = (
            np.asarray(c.home_quaternion, dtype=np.float64)
            if c.home_quaternion is not None
            else self.backend.read().quaternion
        )
        if c.dry_run:
            logger.info("dry run: homing to %s %s (not moved)", position.tolist(), quaternion.tolist())
            return
        logger.info("homing to %s (w, x, y, z) %s", position.tolist(), np.round(quaternion, 4).tolist())
        self._guiding = False
        self.backend.move_to(position, quaternion)
        if self._connected:
            self.start_episode()

    def start_guiding(self) -> None:
        """Kinesthetic mode: zero stiffness, the expert moves the arm; observations and their limits go on,
        actions are refused (the recorder derives them from the measured poses)."""
        self._require_connected()
        if self._stopped_reason is not None:
            raise RobotStoppedError(f"the robot is stopped ({self._stopped_reason}): call recover() first")
        self.backend.stop()
        if not self.config.dry_run:
            self.backend.start_guiding()
        self._guiding = True

    @property
    def is_guiding(self) -> bool:
        return self._guiding

    def get_observation(self) -> dict[str, float]:
        self._require_connected()
        self._check_motion()
        raw = self.backend.read()
        state = self.state_vector(raw)
        try:
            safety.check_measured(state, self.config.safety)
        except SafetyLimitError as exc:
            self._halt(str(exc))
            raise
        return {key: float(v) for key, v in zip(OBS_KEYS, state, strict=True)}

    def state_vector(self, raw: RawState) -> np.ndarray:
        """(18,) observation.state of one arm reading."""
        wrench = self.wrench_source.wrench(raw)  # (6,)
        pose = pose_coordinates(raw.position, raw.quaternion, self.q_ref)  # (6,)
        return np.concatenate([wrench, pose, raw.twist]).astype(np.float32)  # (18,)

    def send_action(self, action: dict[str, float]) -> dict[str, float]:
        self._require_connected()
        missing = [k for k in ACTION_KEYS if k not in action]
        if missing:
            raise ValueError(
                f"action lacks {missing}: expected the keys {list(ACTION_KEYS)} (m, rad), got "
                f"{sorted(action)}"
            )
        if self._stopped_reason is not None:
            raise RobotStoppedError(f"the robot is stopped ({self._stopped_reason}): call recover() first")
        if self._guiding:
            raise RuntimeError("send_action while guiding (kinesthetic mode): call start_episode() first")
        self._check_motion()
        a = np.array([float(action[k]) for k in ACTION_KEYS])  # (6,)
        target = self.target + a
        try:
            safety.check_action(a, self.config.safety)
            safety.check_target(target, self.config.safety)
        except SafetyLimitError as exc:
            self._halt(str(exc))
            raise
        self.target = target
        position, quaternion = pose_from_coordinates(target, self.q_ref)
        if self.config.dry_run:
            self.dry_run_targets.append(target.copy())
            logger.info("dry run: target %s (not sent)", np.round(target, 4).tolist())
        else:
            self.backend.set_target(position, quaternion)
        return {k: float(v) for k, v in zip(ACTION_KEYS, a, strict=True)}

    def disconnect(self) -> None:
        if not self._connected:
            return
        try:
            self.backend.stop()
        finally:
            self.wrench_source.close()
            self.backend.close()
            self._connected = False

    # ── Stopping and recovering ───────────────────────────────────────────────────────────────────────
    @property
    def stopped_reason(self) -> str | None:
        return self._stopped_reason

    def _halt(self, reason: str) -> None:
        self._stopped_reason = reason
        self._guiding = False
        error = self.backend.stop()
        if error:
            logger.error("stopping after %r: the motion also reported %s", reason, error)

    def _check_motion(self) -> None:
        """Raise if the tracker ended by itself (libfranka reflex, franky force reaction); with auto_recover
        the error is logged, recovered from and the tracker restarted at the measured pose instead."""
        if self.config.dry_run:
            return
        error = self.backend.motion_error()
        if error is None:
            return
        if self.config.auto_recover and self._stopped_reason is None:
            logger.warning("the motion stopped (%s): recover_from_errors and restart (auto_recover)", error)
            self.recover()
            return
        self._halt(error)
        raise RobotStoppedError(
            f"the robot stopped the motion: {error}. Expected it running: check for a collision or a force "
            "above safety.force_stop_n, then call recover() (or set --robot.auto_recover=true)"
        )

    def recover(self) -> None:
        """Clear the robot's errors, re-tare, and resume tracking at the measured pose."""
        self._require_connected()
        self.backend.stop()
        if self.backend.has_errors():
            self.backend.recover()
        self._stopped_reason = None
        self.start_episode()

    def wait_until_still(self, timeout_s: float = 3.0, speed: float = 0.005) -> None:
        """Block until the measured linear speed is below `speed` m/s (before taring, after homing)."""
        deadline = time.monotonic() + timeout_s
        while np.linalg.norm(self.backend.read().twist[:3]) > speed:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the arm did not come to rest (< {speed} m/s) within {timeout_s} s")
            time.sleep(0.01)

    def _require_connected(self) -> None:
        if not self._connected:
            raise ConnectionError(f"{self} is not connected: call connect() first")

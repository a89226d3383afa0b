"""Typed configuration of the Franka robot plugin (`--robot.type=franka_seq2seq`).

Every dataclass validates itself in `__post_init__` and reports every problem at once. Units: m, rad, N,
N m, s. Frames: "base" is the Franka's base frame O (the dataset's world frame on a real arm), "EE" is
franky's end-effector frame (NE_T_EE as set in Desk), "sensor" is the external F/T sensor's own frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

from lerobot.robots.config import RobotConfig

from dataset_tools import schema

ROBOT_TYPE: Final = "franka_seq2seq"
WRENCH_SOURCES: Final = ("franka", "ati_netft")
REALTIME_MODES: Final = ("enforce", "ignore")
# The simulator's per-step action bounds (sim_envs.base_env.ACTION_HIGH, the policy's default
# max_action_step): m for dx dy dz, rad for drx dry drz. tests/franka/test_safety.py pins the equality.
DEFAULT_MAX_ACTION_STEP: Final = (0.02, 0.02, 0.02, 0.05, 0.05, 0.05)


def _is_unit_quaternion(q: tuple[float, ...]) -> bool:
    return len(q) == 4 and all(math.isfinite(v) for v in q) and abs(math.hypot(*q) - 1.0) < 1e-3


def _raise(problems: list[str], what: str) -> None:
    if problems:
        raise ValueError(f"invalid {what}: " + "; ".join(problems))


@dataclass
class NetFTConfig:
    """An ATI Net F/T sensor streaming RDT over UDP (ATI manual 9620-05-NET FT, section "RDT").

    counts_per_force / counts_per_torque: the calibration's "Counts per Force" and "Counts per Torque"
    (the sensor's web page, or its `netftapi2.xml`); the Net F/T default is 1e6 counts per N and per N m.
    sensor_quaternion_in_ee (w, x, y, z) and sensor_position_in_ee (m): the sensor frame's orientation and
    origin in the EE frame (the lever arm: torques are reported about the EE origin)."""

    host: str = "192.168.1.1"
    port: int = 49152
    counts_per_force: float = 1_000_000.0
    counts_per_torque: float = 1_000_000.0
    timeout_s: float = 0.1
    bias_samples: int = 50
    sensor_quaternion_in_ee: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    sensor_position_in_ee: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        p: list[str] = []
        if not self.host:
            p.append("host is empty, expected the sensor's IP address (e.g. 192.168.1.1)")
        if not 0 < self.port < 65536:
            p.append(f"port is {self.port}, expected 1-65535 (the RDT port is 49152)")
        for name in ("counts_per_force", "counts_per_torque", "timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                p.append(f"{name} is {v}, expected a finite value > 0")
        if self.bias_samples < 1:
            p.append(f"bias_samples is {self.bias_samples}, expected >= 1")
        if not _is_unit_quaternion(tuple(self.sensor_quaternion_in_ee)):
            p.append(
                f"sensor_quaternion_in_ee is {self.sensor_quaternion_in_ee}, expected a unit (w, x, y, z)"
            )
        if len(self.sensor_position_in_ee) != 3 or not all(
            math.isfinite(v) for v in self.sensor_position_in_ee
        ):
            p.append(f"sensor_position_in_ee is {self.sensor_position_in_ee}, expected 3 finite values (m)")
        _raise(p, "NetFTConfig")


@dataclass
class WrenchConfig:
    """Where observation.state[0:6] comes from. "franka": libfranka's estimate O_F_ext_hat_K (base frame,
    from the joint torques; no sensor needed, coarse). "ati_netft": an ATI Net F/T on the wrist (below).
    Either way the wrench is tared at the start of every episode (`FrankaSeq2Seq.tare`)."""

    source: str = "franka"
    netft: NetFTConfig = field(default_factory=NetFTConfig)
    tare_samples: int = 20  # franka source: readings averaged for its bias

    def __post_init__(self) -> None:
        p: list[str] = []
        if self.source not in WRENCH_SOURCES:
            p.append(f"source is {self.source!r}, expected one of {WRENCH_SOURCES}")
        if self.tare_samples < 1:
            p.append(f"tare_samples is {self.tare_samples}, expected >= 1")
        _raise(p, "WrenchConfig")


@dataclass
class SafetyConfig:
    """Limits checked on every step; a violation stops the robot and raises `SafetyLimitError`.

    Target limits (checked in send_action before anything is sent): the per-step action bound (per
    component, the policy's max_action_step), a workspace box for the target position (base frame, m) and
    an orientation cone (the angle between the target's tool z axis and the reference's, rad). Measured
    limits (checked in get_observation): force and torque norms of the observed wrench, linear and angular
    EE speed. force_stop_n is also a franky reaction inside the 1 kHz loop (Franka estimate only), and the
    collision thresholds are libfranka's own reflexes (set_collision_behavior)."""

    max_action_step: tuple[float, float, float, float, float, float] = DEFAULT_MAX_ACTION_STEP
    workspace_low: tuple[float, float, float] = (0.25, -0.45, 0.03)
    workspace_high: tuple[float, float, float] = (0.80, 0.45, 0.70)
    cone_half_angle: float = 0.6  # rad
    max_force: float = 40.0  # N
    max_torque: float = 6.0  # N m
    max_linear_speed: float = 0.25  # m/s
    max_angular_speed: float = 1.0  # rad/s
    force_stop_n: float = 50.0  # N, franky reaction on |O_F_ext_hat_K[:3]|
    collision_torque_threshold: float = 20.0  # N m, libfranka reflex
    collision_force_threshold: float = 30.0  # N, libfranka reflex

    def __post_init__(self) -> None:
        p: list[str] = []
        if len(self.max_action_step) != schema.ACTION_DIM or not all(
            math.isfinite(v) and v > 0 for v in self.max_action_step
        ):
            p.append(f"max_action_step is {self.max_action_step}, expected {schema.ACTION_DIM} values > 0")
        lo, hi = tuple(self.workspace_low), tuple(self.workspace_high)
        if len(lo) != 3 or len(hi) != 3:
            p.append(f"workspace_low/high are {lo} / {hi}, expected 3 values each (x, y, z in m)")
        elif not all(math.isfinite(a) and math.isfinite(b) and a < b for a, b in zip(lo, hi, strict=True)):
            p.append(f"workspace_low {lo} must be below workspace_high {hi} on every axis")
        if not 0 < self.cone_half_angle <= math.pi:
            p.append(f"cone_half_angle is {self.cone_half_angle}, expected in (0, pi] rad")
        for name in (
            "max_force",
            "max_torque",
            "max_linear_speed",
            "max_angular_speed",
            "force_stop_n",
            "collision_torque_threshold",
            "collision_force_threshold",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                p.append(f"{name} is {v}, expected a finite value > 0")
        _raise(p, "SafetyConfig")


@RobotConfig.register_subclass(ROBOT_TYPE)
@dataclass(kw_only=True)
class FrankaSeq2SeqConfig(RobotConfig):
    """A Franka Panda / FR3 through franky-control, with the dataset's 18-D observation and 6-D action.

    reference_quaternion: R_ref (w, x, y, z, base frame), the orientation the observation's rotation vector
    is relative to; a policy trained on a converted dataset takes its `reference_quaternion` from
    meta/seq2seq_info.json. None: the EE orientation at connect (logged).
    dry_run: read the state and log the targets, never start a motion.
    auto_recover: after a libfranka reflex, call recover_from_errors and restart tracking; off by default
    (then the error is raised and the robot stays stopped until `recover()`).
    home_position (m, base) / home_quaternion (w, x, y, z, base; None: keep the current orientation): where
    connect() moves the arm first (franky's CartesianMotion at relative_dynamics_factor), e.g. the start
    pose of the demonstrations, which every exploration of the policy's bank starts from. None: no homing.
    Not in dry run (there it is only logged)."""

    robot_ip: str = "172.16.0.2"
    fps: int = schema.DEFAULT_FPS
    dry_run: bool = False
    auto_recover: bool = False
    realtime: str = "enforce"
    reference_quaternion: tuple[float, float, float, float] | None = None
    translational_stiffness: float = 600.0  # N/m, the simulator's (sim_envs.robot.ImpedanceGains)
    rotational_stiffness: float = 40.0  # N m/rad
    relative_dynamics_factor: float = 0.1  # franky's scale on velocity/acceleration/jerk for point moves
    home_position: tuple[float, float, float] | None = None
    home_quaternion: tuple[float, float, float, float] | None = None
    wrench: WrenchConfig = field(default_factory=WrenchConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        p: list[str] = []
        if not self.robot_ip:
            p.append("robot_ip is empty, expected the FCI address (Desk > Settings > Network)")
        if not 1 <= self.fps <= 1000:
            p.append(
                f"fps is {self.fps}, expected 1-1000 (the dataset's fps, {schema.DEFAULT_FPS} by default)"
            )
        if self.realtime not in REALTIME_MODES:
            p.append(f"realtime is {self.realtime!r}, expected one of {REALTIME_MODES}")
        if self.reference_quaternion is not None and not _is_unit_quaternion(
            tuple(self.reference_quaternion)
        ):
            p.append(
                f"reference_quaternion is {self.reference_quaternion}, expected a unit (w, x, y, z) or None"
            )
        for name in ("translational_stiffness", "rotational_stiffness"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                p.append(f"{name} is {v}, expected a finite value > 0")
        if not 0 < self.relative_dynamics_factor <= 1:
            p.append(f"relative_dynamics_factor is {self.relative_dynamics_factor}, expected in (0, 1]")
        if self.home_position is not None:
            lo, hi = self.safety.workspace_low, self.safety.workspace_high
            if len(self.home_position) != 3 or not all(
                a <= v <= b for v, a, b in zip(self.home_position, lo, hi, strict=True)
            ):
                p.append(
                    f"home_position is {self.home_position}, expected 3 values (m) inside the workspace box "
                    f"{tuple(lo)} - {tuple(hi)}"
                )
        elif self.home_quaternion is not None:
            p.append("home_quaternion is set without home_position: give both, or home_position alone")
        if self.home_quaternion is not None and not _is_unit_quaternion(tuple(self.home_quaternion)):
            p.append(f"home_quaternion is {self.home_quaternion}, expected a unit (w, x, y, z) or None")
        _raise(p, "FrankaSeq2SeqConfig")

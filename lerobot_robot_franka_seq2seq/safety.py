"""The safety limits as pure checks: each returns nothing or raises `SafetyLimitError` naming the limit,
the value and the bound. The robot (franka_seq2seq.py) stops the motion before it re-raises, so a
violation always leaves the arm stopped; `FrankaSeq2Seq.recover()` is the one way to move again."""

from __future__ import annotations

import numpy as np

from dataset_tools import schema
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import SafetyConfig
from lerobot_robot_franka_seq2seq.geometry import tool_axis_angle


class SafetyLimitError(RuntimeError):
    """A safety limit was exceeded; the robot has been stopped. `limit` names the SafetyConfig field."""

    def __init__(self, limit: str, value: float | str, bound: float | str, what: str) -> None:
        self.limit, self.value, self.bound = limit, value, bound
        super().__init__(
            f"safety limit {limit}: {what} is {value}, the limit is {bound}; the robot was stopped. "
            "Check the command or the contact, then call robot.recover() (or reconnect) to move again, "
            f"or raise --robot.safety.{limit} if the limit is too tight."
        )


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in np.asarray(v).reshape(-1)) + "]"


def check_action(action: np.ndarray, cfg: SafetyConfig) -> None:
    """Per-step bound: |a_i| <= max_action_step_i for every component (m, rad), and a finite action."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (schema.ACTION_DIM,) or not np.all(np.isfinite(a)):
        raise SafetyLimitError("max_action_step", _fmt(a), f"{schema.ACTION_DIM} finite values", "the action")
    bound = np.asarray(cfg.max_action_step, dtype=np.float64)
    over = np.flatnonzero(np.abs(a) > bound)
    if over.size:
        i = int(over[0])
        raise SafetyLimitError(
            "max_action_step",
            f"{a[i]:.4g}",
            f"+-{bound[i]:.4g}",
            f"action component {schema.ACTION_NAMES[i]} ({schema.ACTION_UNITS[i]})",
        )


def check_target(target: np.ndarray, cfg: SafetyConfig) -> None:
    """Workspace box on the target position (base frame) and the orientation cone on its tool axis."""
    t = np.asarray(target, dtype=np.float64).reshape(6)
    lo, hi = np.asarray(cfg.workspace_low), np.asarray(cfg.workspace_high)
    for i, axis in enumerate("xyz"):
        if t[i] < lo[i]:
            raise SafetyLimitError("workspace_low", f"{t[i]:.4g} m", f"{lo[i]:.4g} m", f"target {axis}")
        if t[i] > hi[i]:
            raise SafetyLimitError("workspace_high", f"{t[i]:.4g} m", f"{hi[i]:.4g} m", f"target {axis}")
    tilt = tool_axis_angle(t)
    if tilt > cfg.cone_half_angle:
        raise SafetyLimitError(
            "cone_half_angle",
            f"{tilt:.4g} rad",
            f"{cfg.cone_half_angle:.4g} rad",
            "the target's tool-axis tilt from the reference orientation",
        )


def check_measured(state: np.ndarray, cfg: SafetyConfig) -> None:
    """Force and torque norms of the observed wrench, linear and angular EE speed, in an 18-D state."""
    s = np.asarray(state, dtype=np.float64).reshape(schema.STATE_DIM)
    w, v = s[schema.WRENCH_SLICE], s[schema.VELOCITY_SLICE]
    checks = (
        ("max_force", float(np.linalg.norm(w[:3])), cfg.max_force, "|force|", "N"),
        ("max_torque", float(np.linalg.norm(w[3:])), cfg.max_torque, "|torque|", "N m"),
        ("max_linear_speed", float(np.linalg.norm(v[:3])), cfg.max_linear_speed, "|EE linear speed|", "m/s"),
        (
            "max_angular_speed",
            float(np.linalg.norm(v[3:])),
            cfg.max_angular_speed,
            "|EE angular speed|",
            "rad/s",
        ),
    )
    if not np.all(np.isfinite(s)):
        raise SafetyLimitError("observation", _fmt(s), "finite values", "the observed state")
    for limit, value, bound, what, unit in checks:
        if value > bound:
            raise SafetyLimitError(limit, f"{value:.4g} {unit}", f"{bound:.4g} {unit}", what)

"""Wrench sources for observation.state[0:6]: the external wrench on the tool, base frame (N, N m).

`FrankaEstimate` is libfranka's O_F_ext_hat_K (base frame, about the stiffness frame K = EE by default),
estimated from the joint torques; `NetFTWrench` is an ATI Net F/T on the wrist (netft.py), rotated and
moved from the sensor frame to the EE frame (config: rotation and lever arm) and then to the base frame
with the measured EE orientation. Both are tared at the start of an episode: the bias is the mean reading
at rest, in the base frame for the estimate and in the sensor frame for the Net F/T (so that the tool's
weight is removed at the pose where it was tared; a large change of orientation brings it back, see
docs/hardware.md, "Gravity check").
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from lerobot_robot_franka_seq2seq.backend import RawState
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import NetFTConfig, WrenchConfig
from lerobot_robot_franka_seq2seq.geometry import wrench_to_base
from lerobot_robot_franka_seq2seq.netft import NetFTClient


class WrenchSource(Protocol):
    frame: str  # written to the dataset's meta/seq2seq_info.json: what the six numbers are

    def open(self) -> None: ...

    def close(self) -> None: ...

    def tare(self, states: list[RawState]) -> None:
        """Remove the bias, with the arm at rest; `states` are arm readings taken just before."""

    def wrench(self, state: RawState) -> np.ndarray:
        """(6,) external wrench on the tool, base frame, at the time of `state`."""


class FrankaEstimate:
    frame = "base frame, about the stiffness frame K (libfranka O_F_ext_hat_K), tared at episode start"

    def __init__(self) -> None:
        self.bias = np.zeros(6)  # (6,)

    def open(self) -> None:
        return None

    def close(self) -> None:
        return None

    def tare(self, states: list[RawState]) -> None:
        self.bias = np.mean([s.franka_wrench for s in states], axis=0)  # (6,)

    def wrench(self, state: RawState) -> np.ndarray:
        return state.franka_wrench - self.bias


class NetFTWrench:
    frame = (
        "base frame, about the EE origin (ATI Net F/T via the sensor-to-EE transform), tared at episode start"
    )

    def __init__(self, config: NetFTConfig, client: NetFTClient | None = None) -> None:
        self.config = config
        self.client = client or NetFTClient(config)
        self._q_se = np.asarray(config.sensor_quaternion_in_ee, dtype=np.float64)
        self._p_se = np.asarray(config.sensor_position_in_ee, dtype=np.float64)

    def open(self) -> None:
        self.client.open()

    def close(self) -> None:
        self.client.close()

    def tare(self, states: list[RawState]) -> None:
        self.client.tare()

    def wrench(self, state: RawState) -> np.ndarray:
        return wrench_to_base(self.client.wrench(), self._q_se, self._p_se, state.quaternion)


def make_wrench_source(config: WrenchConfig) -> WrenchSource:
    if config.source == "ati_netft":
        return NetFTWrench(config.netft)
    return FrankaEstimate()

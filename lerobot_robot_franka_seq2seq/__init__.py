"""A LeRobot robot plugin for the Franka Panda / FR3 (franky-control) with lerobot-seq2seq's 18-D observation
and 6-D action. Importing it registers `--robot.type=franka_seq2seq`; franky itself is imported only when a
`FrankyBackend` connects (the optional `franka` extra). docs/hardware.md is the user's guide."""

from lerobot_robot_franka_seq2seq.backend import Backend, FrankyBackend, RawState
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import (
    FrankaSeq2SeqConfig,
    NetFTConfig,
    SafetyConfig,
    WrenchConfig,
)
from lerobot_robot_franka_seq2seq.franka_seq2seq import FrankaSeq2Seq, RobotStoppedError
from lerobot_robot_franka_seq2seq.safety import SafetyLimitError

__all__ = [
    "Backend",
    "FrankaSeq2Seq",
    "FrankaSeq2SeqConfig",
    "FrankyBackend",
    "NetFTConfig",
    "RawState",
    "RobotStoppedError",
    "SafetyConfig",
    "SafetyLimitError",
    "WrenchConfig",
]

"""`--teleop.type=seq2seq_expert`: the task's scripted expert as a LeRobot teleoperator (the device:
seq2seq_expert.py). It drives the `seq2seq_sim` robot whose `--robot.id` is `--teleop.robot_id`."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators import TeleoperatorConfig

from lerobot_seq2seq.devices.config_seq2seq_sim import DEFAULT_ID


@TeleoperatorConfig.register_subclass("seq2seq_expert")
@dataclass(kw_only=True)
class Seq2SeqExpertConfig(TeleoperatorConfig):
    """robot_id: the `--robot.id` of the seq2seq_sim robot this expert sees and drives (same process)."""

    robot_id: str = DEFAULT_ID

    def __post_init__(self) -> None:
        if not self.robot_id:
            raise ValueError(
                "seq2seq_expert teleoperator: --teleop.robot_id is empty, expected the --robot.id of the "
                f"seq2seq_sim robot it drives (default {DEFAULT_ID!r})"
            )

"""`--robot.type=seq2seq_sim`: a task of sim_envs as a LeRobot robot (the device: seq2seq_sim.py).

It takes the task the way LeRobot's own sim robot does, `--robot.env.type=door_open` (any of our tasks, with
the env's options: `--robot.env.randomize=realistic`, `--robot.env.episode_length=...`), plus `--robot.seed`:
episode k of a session is reset with seed `seed + k` (so a recording can be replayed, and matches
`seq2seq-dataset record --seed` episode for episode while the expert succeeds).
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots import RobotConfig
from lerobot.robots.sim_robot import SimRobotConfig

from dataset_tools.schema import EVAL_SEED_BASE
from sim_envs.base_env import CONTROL_DT
from sim_envs.lerobot_envs import Seq2SeqEnvConfig
from sim_envs.tasks import task_names

DEFAULT_ID = "seq2seq_sim"  # the id a seq2seq_expert teleoperator pairs with by default


@RobotConfig.register_subclass("seq2seq_sim")
@dataclass(kw_only=True)
class Seq2SeqSimConfig(SimRobotConfig):
    """A task of sim_envs (`env`: one of our EnvConfigs, e.g. `--robot.env.type=door_open`), reset with seed
    `seed + k` for its k-th episode. A `SimRobotConfig`, so that LeRobot's scripts treat it as a sim robot
    (episodes start with a reset and end with the env's episode)."""

    id: str | None = DEFAULT_ID
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        problems = []
        if not isinstance(self.env, Seq2SeqEnvConfig):
            problems.append(
                f"--robot.env.type={getattr(self.env, 'type', type(self.env).__name__)!r} is not a task of "
                f"this plugin: expected one of {task_names()} (other envs: --robot.type=sim)"
            )
        elif self.env.fps != round(1 / CONTROL_DT):
            problems.append(
                f"--robot.env.fps={self.env.fps}, expected {round(1 / CONTROL_DT)}: the tasks step their "
                f"controller every {CONTROL_DT:g} s, whatever the config says"
            )
        if self.task_id not in (None, 0):
            problems.append(f"--robot.task_id={self.task_id}, expected none or 0: our tasks have one variant")
        if not 0 <= self.seed < EVAL_SEED_BASE:
            problems.append(
                f"--robot.seed={self.seed}, expected 0 <= seed < {EVAL_SEED_BASE}: evaluation seeds start "
                "there, and recorded demonstrations must not share them"
            )
        if not self.id:
            problems.append("--robot.id is empty: expected a name, which --teleop.robot_id repeats")
        if problems:
            raise ValueError("seq2seq_sim robot: " + "; ".join(problems))

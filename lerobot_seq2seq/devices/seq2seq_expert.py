"""`Seq2SeqExpert`: the task's scripted expert (the same one `seq2seq-dataset record` runs) as a LeRobot
teleoperator, driving the `Seq2SeqSim` robot it is paired with (`--teleop.robot_id`).

Each `get_action()` reads the robot's `expert_view()` (o_t and the env's info) and plays what
`sim_envs.experts.run_expert_episode` plays: on a new episode the exploration expert is reset (with the
generator `default_rng([seed, 7])` of that function), when it is done the skill expert is reset on the
observation and info after the exploration, and the episode's demonstration ends with the skill's last
action. The action is the expert's 6-D displacement (`dx .. drz`), `phase` (0 exploration, 1 skill) and
`end_of_demonstration` (1 on the skill's last action: the robot ends the episode after applying it; the
env's own end, success or step limit, comes first when it does). After the end, until the next episode, it
sends a zero displacement (lerobot-record's reset phase), which the robot does not apply.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from dataset_tools import schema
from lerobot_seq2seq.devices.config_seq2seq_expert import Seq2SeqExpertConfig
from lerobot_seq2seq.devices.seq2seq_sim import END_NAME, PHASE_NAME, Seq2SeqSim, paired_robot
from sim_envs.experts import Expert

RNG_STREAM = 7  # run_expert_episode's generator: default_rng([seed, 7])


class Seq2SeqExpert(Teleoperator):
    """The task's exploration then oracle skill, acting on the paired robot's env (module docstring)."""

    config_class = Seq2SeqExpertConfig
    name = "seq2seq_expert"

    def __init__(self, config: Seq2SeqExpertConfig):
        super().__init__(config)
        self.config = config
        self.robot: Seq2SeqSim | None = None
        self._exploration: Expert | None = None
        self._skill: Expert | None = None
        self._episode = -1  # the robot's episode counter the experts were reset for
        self._phase = schema.PHASE_EXPLORATION
        self._finished = True
        self._rng = np.random.default_rng([0, RNG_STREAM])  # replaced at every episode's start

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys((*schema.ACTION_NAMES, PHASE_NAME, END_NAME), float)

    @cached_property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.robot is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Pair with the robot `config.robot_id` and make its task's experts (`TaskSpec.make_exploration` /
        `make_skill`)."""
        robot = paired_robot(self.config.robot_id)
        self._exploration = robot.spec.make_exploration()
        self._skill = robot.spec.make_skill()
        self._episode = -1
        self.robot = robot

    def disconnect(self) -> None:
        self.robot = None

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        pass

    @property
    def phase(self) -> float:
        """The phase of the last action (schema.PHASE_EXPLORATION or PHASE_SKILL)."""
        return self._phase

    @check_if_not_connected
    def get_action(self) -> RobotAction:
        assert self.robot is not None and self._exploration is not None and self._skill is not None
        if not self.robot.is_connected:
            raise RuntimeError(
                f"seq2seq_expert: its robot {self.config.robot_id!r} is not connected: connect the robot "
                "before asking the expert for actions (lerobot-record does)"
            )
        view = self.robot.expert_view()
        if view.episode != self._episode:  # a new episode: the exploration starts (run_expert_episode)
            self._episode = view.episode
            self._rng = np.random.default_rng([int(view.seed), RNG_STREAM])
            self._exploration.reset(view.state, view.info, self._rng)
            self._phase, self._finished = schema.PHASE_EXPLORATION, False
        if view.ended or self._finished:
            return self._action(np.zeros(schema.ACTION_DIM, dtype=np.float32), end=True)
        if self._phase == schema.PHASE_EXPLORATION and self._exploration.done:
            self._skill.reset(view.state, view.info, self._rng)  # on the state after the exploration
            self._phase = schema.PHASE_SKILL
        expert = self._exploration if self._phase == schema.PHASE_EXPLORATION else self._skill
        if expert.done:  # a skill with no action at all: nothing more to demonstrate
            self._finished = True
            return self._action(np.zeros(schema.ACTION_DIM, dtype=np.float32), end=True)
        a = np.asarray(expert.act(view.state, view.info), dtype=np.float32)  # (6,)
        self._finished = self._phase == schema.PHASE_SKILL and self._skill.done
        return self._action(a, end=self._finished)

    def _action(self, a: np.ndarray, end: bool) -> RobotAction:
        out: RobotAction = {name: float(v) for name, v in zip(schema.ACTION_NAMES, a, strict=True)}
        out[PHASE_NAME] = self._phase
        out[END_NAME] = float(end)
        return out

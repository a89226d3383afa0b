"""`Seq2SeqSim`: a task of sim_envs behind LeRobot 0.7.1's `Robot` interface, with what a demonstration needs.

LeRobot's own sim robot (`--robot.type=sim`) drives our envs too, but through LeRobot's vector env,
which keeps `observation.state` and the cameras only: the hidden object pose and the env's `info` (which
the scripted expert plans from) do not come through, nor can it record a phase. This robot owns the task's
gymnasium env (`TaskSpec.make_env`, Box observation) and steps it itself, once per `send_action`, at the
task's control rate (10 Hz: `descriptor.fps`, which lerobot-record checks against `--dataset.fps`). It
subclasses LeRobot's `SimRobot` for its contract only (`start_episode`, `episode_ended`, `descriptor`: what
lerobot-record and lerobot-rollout ask a sim robot), not its vector env: `SimRobot.__init__` is not run.

Observation (`observation_features`, all floats; LeRobot stores them as one `observation.state` vector):

| components                  | meaning                                                        |
|-----------------------------|----------------------------------------------------------------|
| fx .. wz (18)               | o_t, the schema's observation.state (dataset_tools/schema.py)  |
| obj_x, obj_y, obj_yaw (3)   | e, the hidden object pose: an oracle label, constant per episode |

Action (`action_features`; LeRobot stores the dict `send_action` returns, `record_sent_action`):

| component            | sent by the teleoperator                  | recorded                                |
|----------------------|-------------------------------------------|-----------------------------------------|
| dx .. drz (6)        | target displacement (m, rad)              | the applied one (clipped to the bounds) |
| phase                | 0 exploration, 1 skill (schema's codes)   | as sent                                 |
| success              | optional, ignored                         | the env's is_success after this action  |
| end_of_demonstration | optional: 1 on the demonstration's last   | not recorded                            |

Episodes: `start_episode()` resets the env with seed `config.seed + k` for the session's k-th episode (an
episode counts once an action has been sent in it, so the reset at `connect()` and lerobot-record's reset
before its first episode are the same episode); the episode ends (`episode_ended`) when the env terminates
(success, unstable simulation) or truncates (step limit), or after an action sent with
`end_of_demonstration`; actions sent after the end are not applied (as LeRobot's sim robot).

Pairing: every robot registers under its `config.id` while it is alive (`paired_robot(id)`), which is how a
`seq2seq_expert` teleoperator built from its own config finds it (lerobot_seq2seq/devices/__init__.py).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Final

import numpy as np
from lerobot.lerobot_types import RobotAction, RobotObservation
from lerobot.robots import Robot
from lerobot.robots.sim_robot import SimRobot
from lerobot.sim import EnvDescriptor
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected
from lerobot.utils.feature_spec import FeatureSpec

from dataset_tools import schema
from lerobot_seq2seq.devices.config_seq2seq_sim import Seq2SeqSimConfig
from sim_envs.lerobot_envs import Seq2SeqEnvConfig
from sim_envs.tasks import TaskSpec

PHASE_NAME: Final = schema.features()[schema.PHASE]["names"][0]  # "phase"
SUCCESS_NAME: Final = "success"
END_NAME: Final = "end_of_demonstration"  # a control key of the action, never recorded
RAW_STATE_NAMES: Final[tuple[str, ...]] = schema.STATE_NAMES + schema.HIDDEN_NAMES
RAW_ACTION_NAMES: Final[tuple[str, ...]] = (*schema.ACTION_NAMES, PHASE_NAME, SUCCESS_NAME)
SEMANTICS: Final = "seq2seq-sim-delta-v1"

_ROBOTS: weakref.WeakValueDictionary[str, Seq2SeqSim] = weakref.WeakValueDictionary()


@dataclass(frozen=True)
class ExpertView:
    """What the scripted expert may see of the sim, at the current step: the episode (its counter and
    seed), the observation o_t (18,) and the env's info (hidden state, target pose, ...), and whether the
    episode has ended."""

    episode: int
    seed: int
    state: np.ndarray  # (18,)
    info: dict[str, Any]
    ended: bool


def paired_robot(robot_id: str) -> Seq2SeqSim:
    """The live `Seq2SeqSim` with `config.id == robot_id` (a LookupError naming the live ones otherwise)."""
    robot = _ROBOTS.get(robot_id)
    if robot is None:
        live = ", ".join(repr(k) for k in _ROBOTS) or "none"
        raise LookupError(
            f"no seq2seq_sim robot with id {robot_id!r} in this process (live: {live}): build the robot "
            "first (lerobot-record does) and pass --teleop.robot_id equal to its --robot.id"
        )
    return robot


def _ref(key: str, names: tuple[str, ...], part: tuple[str, ...]) -> str:
    """The converter's reference `key[a:b]` (or `key[i]`) of the consecutive components `part` of `names`."""
    a = names.index(part[0])
    if names[a : a + len(part)] != part:
        raise AssertionError(f"{part} are not consecutive in {names}")
    return f"{key}[{a}]" if len(part) == 1 else f"{key}[{a}:{a + len(part)}]"


def conversion_mapping(spec: TaskSpec) -> dict[str, Any]:
    """The `seq2seq-dataset convert` mapping (docs/dataset-format.md) that turns what lerobot-record wrote
    with this robot on task `spec` into the schema's dataset, computed from the raw layout's names;
    configs/mappings/seq2seq_sim_<task>.json is this, written out (a test keeps them equal)."""
    s, a = RAW_STATE_NAMES, RAW_ACTION_NAMES
    names = schema.STATE_NAMES
    return {
        "format": "lerobot",
        "task": spec.task,
        "wrench": _ref(OBS_STATE, s, names[schema.WRENCH_SLICE]),
        "wrench_frame": "world",
        "position": _ref(OBS_STATE, s, names[schema.POSE_SLICE][:3]),
        # already R_ref^T R_ee as a rotation vector: the identity reference keeps it as it is
        "orientation": {"rotvec": _ref(OBS_STATE, s, names[schema.POSE_SLICE][3:])},
        "reference_quaternion": "identity",
        "velocity": _ref(OBS_STATE, s, names[schema.VELOCITY_SLICE]),
        "action": _ref(ACTION, a, schema.ACTION_NAMES),
        "boundary": {"phase_column": _ref(ACTION, a, (PHASE_NAME,))},
        "hidden_state": _ref(OBS_STATE, s, schema.HIDDEN_NAMES),
        "success": _ref(ACTION, a, (SUCCESS_NAME,)),
    }


def _float_of(name: str, value: Any) -> float:
    """`value` as a finite float (a ValueError naming the component otherwise)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"seq2seq_sim action {name!r} = {value!r}, expected one finite number (a scalar, not an array)"
        ) from None
    if not np.isfinite(x):
        raise ValueError(f"seq2seq_sim action {name!r} = {x}, expected a finite number")
    return x


class Seq2SeqSim(SimRobot):
    """A task of sim_envs as a robot, with the labels a demonstration needs (see the module docstring)."""

    config_class = Seq2SeqSimConfig
    name = "seq2seq_sim"
    supports_command_hold = True
    record_sent_action = True  # record the applied (clipped) displacement and the success it led to

    def __init__(self, config: Seq2SeqSimConfig):
        Robot.__init__(
            self, config
        )  # not SimRobot.__init__: it builds LeRobot's vector env, which we replace
        self.config = config
        env_cfg = config.env
        assert isinstance(env_cfg, Seq2SeqEnvConfig)  # Seq2SeqSimConfig.__post_init__ refuses the others
        self.spec: TaskSpec = env_cfg.task_spec
        self.robot_type = schema.ROBOT_TYPE
        self._env = self.spec.make_env(
            obs_type="state", randomization=env_cfg.randomize, max_episode_steps=env_cfg.episode_length
        )
        self.descriptor = EnvDescriptor(
            sim_type="gym",
            semantics=SEMANTICS,
            features=(
                FeatureSpec(
                    OBS_STATE, (len(RAW_STATE_NAMES),), "float32", names=RAW_STATE_NAMES, semantics=SEMANTICS
                ),
            ),
            action_feature=FeatureSpec(
                ACTION, (len(RAW_ACTION_NAMES),), "float32", names=RAW_ACTION_NAMES, semantics=SEMANTICS
            ),
            control_mode="delta",
            fps=float(env_cfg.fps),
            tasks={self.spec.name: [0]},
            max_episode_steps=env_cfg.episode_length,
            robot_type=schema.ROBOT_TYPE,
        )
        self._connected = False
        self._episodes = 0  # episodes of this session with at least one action
        self._resets = 0
        self._steps = 0
        self._seed = config.seed
        self._state: np.ndarray = np.zeros(schema.STATE_DIM, dtype=np.float32)  # (18,)
        self._info: dict[str, Any] = {}
        self._ended = False
        self._success = False
        if config.id in _ROBOTS:
            self._env.close()
            raise ValueError(
                f"a seq2seq_sim robot with id {config.id!r} is already alive in this process: give this one "
                "another --robot.id (and its teleoperator the same --teleop.robot_id)"
            )
        assert config.id is not None
        _ROBOTS[config.id] = self

    # ---- features ----------------------------------------------------------------------------------------
    @property
    def cameras(self) -> dict[str, str]:
        return {}

    @cached_property
    def observation_features(self) -> dict[str, type | tuple[int, ...]]:
        return dict.fromkeys(RAW_STATE_NAMES, float)

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(RAW_ACTION_NAMES, float)

    # ---- connection --------------------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self._connected

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        self.start_episode()  # the first episode, so that there is a state to observe
        self._connected = True

    def disconnect(self) -> None:
        """Close the env and leave the pairing registry (another robot may take this id then)."""
        self._env.close()
        self._connected = False
        if self.config.id is not None and _ROBOTS.get(self.config.id) is self:
            del _ROBOTS[self.config.id]

    # ---- episodes ----------------------------------------------------------------------------------------
    def start_episode(self, seed: int | None = None) -> None:
        """Reset the env: with `seed`, or `config.seed + k` for the session's k-th episode."""
        if self._steps > 0:
            self._episodes += 1
        self._seed = self.config.seed + self._episodes if seed is None else int(seed)
        obs, info = self._env.reset(seed=self._seed)
        self._state = np.asarray(obs, dtype=np.float32).copy()
        self._info = dict(info)
        self._resets += 1
        self._steps = 0
        self._ended = False
        self._success = False
        self.latest = None  # SimRobot's last StepResult: not kept here (see `expert_view`)

    @property
    def episode_ended(self) -> bool:
        return self._ended

    @property
    def episode_seed(self) -> int:
        """The seed the current episode was reset with."""
        return self._seed

    def expert_view(self) -> ExpertView:
        """What the paired expert sees now (copies: the caller may keep them)."""
        return ExpertView(
            episode=self._resets,
            seed=self._seed,
            state=self._state.copy(),
            info={k: np.copy(v) if isinstance(v, np.ndarray) else v for k, v in self._info.items()},
            ended=self._ended,
        )

    def hold(self) -> None:
        """Nothing to do: the simulation advances only on send_action()."""

    # ---- observation and action --------------------------------------------------------------------------
    @check_if_not_connected
    def get_observation(self) -> RobotObservation:
        hidden = np.asarray(self._info["hidden_state"], dtype=np.float32)  # (3,)
        values = np.concatenate([self._state, hidden])  # (21,)
        return {name: float(v) for name, v in zip(RAW_STATE_NAMES, values, strict=True)}

    @check_if_not_connected
    def send_action(self, action: RobotAction) -> RobotAction:
        """Step the env once with the displacement `action[dx..drz]` (unless the episode has ended) and
        return what was applied, the phase label and the success it led to (module docstring)."""
        required = (*schema.ACTION_NAMES, PHASE_NAME)
        known = (*required, SUCCESS_NAME, END_NAME)
        missing = [k for k in required if k not in action]
        unknown = sorted(set(action) - set(known))
        if missing or unknown:
            raise ValueError(
                f"seq2seq_sim takes the action keys {list(required)} (optional: {SUCCESS_NAME!r}, "
                f"{END_NAME!r}); missing {missing}, unknown {unknown}: a teleoperator must send the 6-D "
                "displacement and the phase, as --teleop.type=seq2seq_expert does"
            )
        a = np.array([_float_of(k, action[k]) for k in schema.ACTION_NAMES], dtype=np.float32)  # (6,)
        phase = _float_of(PHASE_NAME, action[PHASE_NAME])
        if phase not in (schema.PHASE_EXPLORATION, schema.PHASE_SKILL):
            raise ValueError(
                f"seq2seq_sim action 'phase' = {phase}, expected {schema.PHASE_EXPLORATION} (exploration) or "
                f"{schema.PHASE_SKILL} (skill)"
            )
        end = bool(_float_of(END_NAME, action.get(END_NAME, 0.0)))
        applied: np.ndarray = np.zeros(schema.ACTION_DIM, dtype=np.float32)  # (6,) none after the end
        if not self._ended:
            obs, _, terminated, truncated, info = self._env.step(a)
            self._state = np.asarray(obs, dtype=np.float32).copy()
            self._info = dict(info)
            self._steps += 1
            applied = np.asarray(info["applied_action"], dtype=np.float32)
            self._success = self._success or bool(info["is_success"])
            self._ended = bool(terminated or truncated or end)
        sent = {name: float(v) for name, v in zip(schema.ACTION_NAMES, applied, strict=True)}
        sent[PHASE_NAME] = phase
        sent[SUCCESS_NAME] = float(self._success)
        return sent

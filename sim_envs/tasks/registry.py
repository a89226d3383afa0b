"""The one list of tasks. Every tool (record, eval, replay, demo, bench/, experiments/) asks it; none names a
task.

A task is a task file (an `ImpedanceEnv` subclass, its geometry and a `TaskSpec` named `TASK`; its experts may
live beside it) and one entry in `sim_envs/tasks/__init__.py`. `register_task` also registers the task's
gymnasium ids, and LeRobot's `EnvConfig` (sim_envs/lerobot_envs.py listens for new tasks), so a task
registered at run time, e.g. by a test, is known to every tool at once.

Everything the tools need is named by the spec or read from the env at run time: the per-episode metrics come
from `info` (`Metric`), the geometry the replay draws is read from the compiled model (`scene_bodies`).
References to experts are import strings ("module:attribute"), resolved when used, so task files stay light
and free of import cycles.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, Literal

import gymnasium as gym

REDUCTIONS: Final = ("final", "max", "min", "mean", "any")
# "state": Box(18,); "lerobot": Dict(agent_pos); "pixels_agent_pos": Dict(agent_pos, pixels), the frame the
# env renders (LeRobot 0.7's lerobot-eval writes its videos from the observation's pixels, not render()).
OBS_TYPES: Final = ("state", "lerobot", "pixels_agent_pos")


@dataclass(frozen=True)
class Metric:
    """A per-episode figure read from the env's `info[key]` after every step and reduced over the episode
    (`final`: the last step's value; `max`, `min`, `mean`; `any`: True if it was ever true)."""

    key: str
    label: str
    unit: str = ""
    reduce: Literal["final", "max", "min", "mean", "any"] = "final"

    def __post_init__(self) -> None:
        if self.reduce not in REDUCTIONS:
            raise ValueError(f"Metric {self.key!r}: reduce={self.reduce!r}, expected one of {REDUCTIONS}")

    @property
    def name(self) -> str:
        """The name reports use: e.g. `final_hinge_angle`, `max_latch_deflection`."""
        return f"{self.reduce}_{self.key}"

    def of(self, values: list[float]) -> float:
        """Reduce one episode's per-step values (NaN for an episode without steps)."""
        if not values:
            return float("nan")
        if self.reduce == "final":
            return float(values[-1])
        if self.reduce == "max":
            return float(max(values))
        if self.reduce == "min":
            return float(min(values))
        if self.reduce == "any":
            return float(any(bool(v) for v in values))
        return float(sum(values) / len(values))


@dataclass(frozen=True)
class TaskSpec:
    """One task, as every tool sees it.

    name: the `--env` / `--env.type` name. env_entry_point: "module:Class" of the env. gym_id: the Box
    observation id; lerobot_gym_id: the Dict twin LeRobot makes. LeRobot 0.7 builds an env whose id is not
    registered yet (as in its worker processes, `--eval.use_async_envs=true`) by importing the id's
    namespace, so the built-in tasks' twins live in the namespace `sim_envs` (`sim_envs/DoorOpenLeRobot-v0`),
    whose import registers them; a task registered at run time (a test's) runs in-process only. task: the
    language task string (datasets, lerobot-eval). hidden_names / hidden_units: the hidden state e's
    components; hidden_low / hidden_high: the bounds of its reset distribution.
    exploration, skill, blind_skill: "module:attribute" of callables returning an `Expert` (blind_skill: the
    skill planned at the nominal pose, the floor a policy that ignores touch gets). metrics: what reports
    read from `info`. scene_bodies: the bodies of the task's objects the replay draws (their geoms are read
    from the compiled model).
    """

    name: str
    env_entry_point: str
    gym_id: str
    lerobot_gym_id: str
    task: str
    hidden_names: tuple[str, ...]
    hidden_units: tuple[str, ...]
    exploration: str
    skill: str
    blind_skill: str
    hidden_low: tuple[float, ...] = ()  # the reset distribution's bounds of e (uniform), in hidden_units
    hidden_high: tuple[float, ...] = ()
    metrics: tuple[Metric, ...] = ()
    scene_bodies: tuple[str, ...] = ()
    max_episode_steps: int = 100
    description: str = ""

    def __post_init__(self) -> None:
        problems = []
        if not self.name.isidentifier():
            problems.append(f"name={self.name!r}, expected an identifier such as 'snap_on'")
        for ref in ("env_entry_point", "exploration", "skill", "blind_skill"):
            value = getattr(self, ref)
            if ":" not in value:
                problems.append(f"{ref}={value!r}, expected 'module:attribute'")
        if len(self.hidden_names) != len(self.hidden_units):
            problems.append(
                f"hidden_names has {len(self.hidden_names)} entries, hidden_units {len(self.hidden_units)}: "
                "expected one unit per name"
            )
        if len(self.hidden_low) != len(self.hidden_high) or (
            self.hidden_low and len(self.hidden_low) != len(self.hidden_names)
        ):
            problems.append("hidden_low / hidden_high: expected one bound per hidden_names entry, or none")
        if self.max_episode_steps < 1:
            problems.append(f"max_episode_steps={self.max_episode_steps}, expected >= 1")
        if problems:
            raise ValueError(f"TaskSpec {self.name!r}: " + "; ".join(problems))

    def gym_id_for(self, obs_type: str = "state") -> str:
        """The Box-observation id ("state") or the LeRobot dict twin ("lerobot", "pixels_agent_pos": the
        same id, made with that obs_type)."""
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type={obs_type!r}, expected one of {OBS_TYPES}")
        return self.gym_id if obs_type == "state" else self.lerobot_gym_id

    def make_env(self, obs_type: str = "state", **kwargs: Any) -> gym.Env:
        """gymnasium.make of the task's env (kwargs: render_mode, max_episode_steps, ...)."""
        return gym.make(self.gym_id_for(obs_type), **{"obs_type": obs_type, **kwargs})

    def make_exploration(self) -> Any:
        return resolve(self.exploration)()

    def make_skill(self) -> Any:
        return resolve(self.skill)()

    def make_blind_skill(self) -> Any:
        return resolve(self.blind_skill)()

    @property
    def env_class(self) -> type:
        cls: type = resolve(self.env_entry_point)
        return cls


def resolve(ref: str) -> Any:
    """The attribute named by "module:attribute"."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


_TASKS: dict[str, TaskSpec] = {}
_LISTENERS: list[Callable[[TaskSpec], None]] = []


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add a task: its gymnasium ids and every listener's registration (LeRobot's EnvConfig). Registering
    the same spec twice is a no-op; another spec under a taken name is refused."""
    old = _TASKS.get(spec.name)
    if old is not None:
        if old == spec:
            return spec
        raise ValueError(f"task {spec.name!r} is already registered with another spec: choose another name")
    for gym_id, obs_type in ((spec.gym_id, "state"), (spec.lerobot_gym_id, "lerobot")):
        if gym_id not in gym.registry:
            gym.register(
                id=gym_id,
                entry_point=spec.env_entry_point,
                max_episode_steps=spec.max_episode_steps,
                kwargs={"obs_type": obs_type, "max_episode_steps": spec.max_episode_steps},
            )
    _TASKS[spec.name] = spec
    for listener in _LISTENERS:
        listener(spec)
    return spec


def on_register(listener: Callable[[TaskSpec], None]) -> None:
    """Call `listener` for every registered task, now and in the future."""
    _LISTENERS.append(listener)
    for spec in list(_TASKS.values()):
        listener(spec)


def task_names() -> list[str]:
    return list(_TASKS)


def get_task(name: str) -> TaskSpec:
    """The task called `name` (or whose gym id is `name`); a KeyError listing the known ones otherwise."""
    if name in _TASKS:
        return _TASKS[name]
    for spec in _TASKS.values():
        if name in (spec.gym_id, spec.lerobot_gym_id):
            return spec
    raise KeyError(f"unknown task {name!r}: expected one of {', '.join(_TASKS) or 'none'} (or their gym ids)")


def all_tasks() -> list[TaskSpec]:
    return list(_TASKS.values())


def task_of_env(env: Any) -> TaskSpec:
    """The task an env instance (possibly wrapped) belongs to: the spec whose env class it is."""
    cls = type(getattr(env, "unwrapped", env))
    for spec in _TASKS.values():
        if cls is spec.env_class:
            return spec
    for spec in _TASKS.values():
        if issubclass(cls, spec.env_class):
            return spec
    raise KeyError(
        f"{cls.__name__} is no registered task's env (tasks: {', '.join(_TASKS) or 'none'}): register a "
        "TaskSpec for it (sim_envs.tasks.register_task)"
    )


def make_registered_env(gym_id: str, **kwargs: Any) -> gym.Env:
    """`gymnasium.make(gym_id, **kwargs)` from a module of this package: a worker process that unpickles it
    (an AsyncVectorEnv's) imports `sim_envs`, which registers the built-in tasks' ids before the make."""
    return gym.make(gym_id, **kwargs)

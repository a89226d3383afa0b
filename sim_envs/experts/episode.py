"""Run one expert episode (exploration then skill) and record it frame by frame; `play_expert` is the one
loop that drives an expert in an env (whole episodes here, the RL baselines' explored start)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_envs.experts.base import Expert

PHASE_EXPLORATION = 0.0  # same codes as dataset_tools/schema.py
PHASE_SKILL = 1.0


@dataclass
class EpisodeRecord:
    """One episode. Frame t = observation before action t. Shapes: T frames."""

    states: np.ndarray  # (T, 18) float32
    actions: np.ndarray  # (T, 6) float32, the applied (clipped) actions
    phases: np.ndarray  # (T,) float32, 0 exploration then 1 skill
    hidden_state: np.ndarray  # (3,) float32
    success: bool
    seed: int
    # (T,) per task metric key (its TaskSpec.metrics, e.g. hinge_angle), info[key] after action t
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    contact_force: np.ndarray = field(
        default_factory=lambda: np.zeros(0, np.float32)
    )  # (T,) N, after action t
    sim_unstable: bool = False
    rewards: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))  # (T,) after action t
    # (18,) float32, the observation after the last action (the one a next step would act on)
    final_state: np.ndarray = field(default_factory=lambda: np.zeros(18, np.float32))
    terminated: bool = False  # the env's terminated flag after the last action

    def __len__(self) -> int:
        return int(self.states.shape[0])


def _state(obs: Any) -> np.ndarray:
    return np.asarray(obs["agent_pos"] if isinstance(obs, dict) else obs, dtype=np.float32)


@dataclass
class Step:
    """One env step of `play_expert`: the observation the expert acted on, its action, and what the env
    returned."""

    state: np.ndarray  # (18,) float32, the observation before the action
    action: np.ndarray  # (6,) the expert's action (before the env's clipping)
    obs: Any
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


@dataclass
class Played:
    """Where `play_expert` left the env."""

    obs: Any
    info: dict[str, Any]
    steps: int
    terminated: bool
    truncated: bool


def play_expert(
    env: Any,
    expert: Expert,
    obs: Any,
    info: dict[str, Any],
    rng: np.random.Generator,
    max_steps: int,
    on_step: Callable[[Step], bool] | None = None,
) -> Played:
    """The one expert roll-out loop: reset `expert` on (obs, info) with `rng`, then step `env` with its
    actions until the expert is done, after `max_steps` steps, on termination or truncation, or when
    `on_step` (called after every step) returns True. Used for whole episodes (run_expert_episode) and for
    the RL baselines' explored start (lerobot_seq2seq/baselines/envs.py)."""
    expert.reset(_state(obs), info, rng)
    steps = 0
    terminated = truncated = False
    while not expert.done and steps < max_steps:
        state = _state(obs)
        a = expert.act(state, info)
        obs, reward, terminated, truncated, info = env.step(a)
        steps += 1
        stop = on_step is not None and on_step(
            Step(state, a, obs, float(reward), bool(terminated), bool(truncated), info)
        )
        if stop or terminated or truncated:
            break
    return Played(obs, info, steps, bool(terminated), bool(truncated))


def run_expert_episode(
    env: Any,
    seed: int,
    exploration: Expert | None = None,
    skill: Expert | None = None,
    hold_steps: int = 0,
) -> EpisodeRecord:
    """Reset `env` with `seed`, run `exploration` then `skill`; stop at success (+ `hold_steps`), when the
    skill is done, on termination or at the step limit. Defaults: the experts of the env's task (its
    `TaskSpec` in the registry). `env` is a task env (possibly wrapped: the wrappers' step/reset are used)."""
    from sim_envs.tasks import task_of_env

    spec = task_of_env(env)
    exploration = exploration if exploration is not None else spec.make_exploration()
    skill = skill if skill is not None else spec.make_skill()
    keys = [m.key for m in spec.metrics]
    rng = np.random.default_rng([int(seed), 7])
    obs, info = env.reset(seed=int(seed))
    limit = int(getattr(env.unwrapped, "max_episode_steps", 100))
    states: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    phases: list[float] = []
    rewards: list[float] = []
    series: dict[str, list[float]] = {k: [] for k in keys}
    force: list[float] = []
    success = unstable = terminated = False
    hold_left: int | None = None

    def record(step: Step) -> bool:  # True: stop (success held for hold_steps)
        nonlocal success, unstable, hold_left, terminated
        states.append(step.state)
        actions.append(np.asarray(step.info["applied_action"], dtype=np.float32))
        phases.append(phase)
        rewards.append(step.reward)
        for k in keys:
            series[k].append(float(step.info[k]))
        force.append(step.info["contact_force"])
        success = success or bool(step.info["is_success"])
        unstable = bool(step.info["sim_unstable"])
        terminated = step.terminated
        if success and hold_left is None:
            hold_left = hold_steps
        if hold_left is not None:
            if hold_left <= 0:
                return True
            hold_left -= 1
        return False

    for phase, expert in ((PHASE_EXPLORATION, exploration), (PHASE_SKILL, skill)):
        played = play_expert(env, expert, obs, info, rng, limit - len(states), record)
        obs, info = played.obs, played.info
        if (hold_left is not None and hold_left <= 0) or unstable or len(states) >= limit:
            break
        if success and phase == PHASE_SKILL:
            break
    return EpisodeRecord(
        states=np.array(states, dtype=np.float32).reshape(-1, 18),
        actions=np.array(actions, dtype=np.float32).reshape(-1, 6),
        phases=np.array(phases, dtype=np.float32),
        hidden_state=np.asarray(info["hidden_state"], dtype=np.float32),
        success=success,
        seed=int(seed),
        metrics={k: np.array(v, dtype=np.float32) for k, v in series.items()},
        contact_force=np.array(force, dtype=np.float32),
        sim_unstable=unstable,
        rewards=np.array(rewards, dtype=np.float32),
        final_state=_state(obs),
        terminated=terminated,
    )

"""The training envs of the RL baselines: the task's env (dense or sparse reward) behind one wrapper that
gives the agent its feature vector (features.py) and a [-1, 1] action box, optionally starting after the
task's scripted exploration (start "explored", see config.py)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_seq2seq.baselines.features import ACTION_DIM, agent_features, feature_dim, to_env_action


class ExplorationError(RuntimeError):
    """The scripted exploration ended the episode before the agent could act."""


class AgentObservation(gym.Wrapper):
    """Observation: the agent's features (D,) float32 (features.agent_features); action: Box(-1, 1, (6,)),
    scaled to the env's bounds. With `explored_start`, reset also plays the task's exploration expert (its
    rng seeded as the evaluation harness seeds it: [seed, 7], or drawn from the env's own generator for an
    unseeded reset) and returns the observation where it ends; its steps are not the agent's."""

    def __init__(self, env: gym.Env, oracle: bool, explored_start: bool = False) -> None:
        super().__init__(env)
        from sim_envs.tasks import task_of_env

        self.spec_task = task_of_env(env)
        self.oracle = oracle
        self.explored_start = explored_start
        self.exploration_steps = 0  # env steps the scripted exploration took at the last reset
        d = feature_dim(oracle)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(d,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)

    def _features(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        state = np.asarray(obs["agent_pos"] if isinstance(obs, dict) else obs, dtype=np.float32)
        t = self.spec_task
        return agent_features(state, info, self.oracle, t.hidden_low, t.hidden_high)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        obs, info = self.env.reset(seed=seed, options=options)
        self.exploration_steps = 0
        if self.explored_start:
            from sim_envs.experts.episode import play_expert

            base = int(seed) if seed is not None else int(self.env.unwrapped.np_random.integers(2**31))
            rng = np.random.default_rng([base, 7])
            played = play_expert(self.env, self.spec_task.make_exploration(), obs, info, rng, 10**9)
            obs, info, self.exploration_steps = played.obs, played.info, played.steps
            if played.terminated or played.truncated:
                raise ExplorationError(
                    f"the scripted exploration ended the episode after {self.exploration_steps} steps "
                    f"(success {info['is_success']}, unstable {info['sim_unstable']}): expected it to "
                    "leave steps for the agent; raise max_episode_steps or use start 'home'"
                )
        return self._features(obs, info), info

    def step(self, action: np.ndarray) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(to_env_action(action))
        return self._features(obs, info), float(reward), terminated, truncated, info


def make_train_env(task: str, oracle: bool, start: str, reward_type: str = "dense") -> AgentObservation:
    """The task's Box-observation env with `reward_type`, wrapped for an agent."""
    import sim_envs

    env = sim_envs.get_task(task).make_env(reward_type=reward_type)
    return AgentObservation(env, oracle=oracle, explored_start=start == "explored")

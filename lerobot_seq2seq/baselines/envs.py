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
    unseeded reset) and returns the observation where it ends; its steps are not the agent's.

    Start-state curriculum (RLConfig.curriculum_steps): with `skill_prefix_max` K > 0 (set by the agent
    between training chunks), an explored start also plays the first k ~ U{0..K} steps of the task's oracle
    skill expert (the harness's generator continued, as run_expert_episode does), so the agent starts closer
    to success; k = 0 is the plain explored start. A prefix that ends the episode (the expert succeeded within
    k steps) is dropped: the episode is reset with the same seed and starts after the exploration.
    `prefix_steps` counts the skill-expert steps its resets played (not the agent's interaction steps)."""

    def __init__(self, env: gym.Env, oracle: bool, explored_start: bool = False) -> None:
        super().__init__(env)
        from sim_envs.tasks import task_of_env

        self.spec_task = task_of_env(env)
        self.oracle = oracle
        self.explored_start = explored_start
        self.exploration_steps = 0  # env steps the scripted exploration took at the last reset
        self.skill_prefix_max = 0  # K of the start-state curriculum (0: off)
        self.prefix_steps = 0  # skill-expert steps played at resets since the agent last zeroed it
        self._base = 0  # the seed of the last explored start (drawn for an unseeded reset)
        d = feature_dim(oracle)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(d,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)

    def _features(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        state = np.asarray(obs["agent_pos"] if isinstance(obs, dict) else obs, dtype=np.float32)
        t = self.spec_task
        return agent_features(state, info, self.oracle, t.hidden_low, t.hidden_high)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if not self.explored_start:
            obs, info = self.env.reset(seed=seed, options=options)
            self.exploration_steps = 0
            return self._features(obs, info), info
        obs, info, rng = self._explored(seed, options)
        k = int(rng.integers(0, self.skill_prefix_max + 1)) if self.skill_prefix_max > 0 else 0
        if k:
            from sim_envs.experts.episode import play_expert

            played = play_expert(self.env, self.spec_task.make_skill(), obs, info, rng, k)
            self.prefix_steps += played.steps
            if played.terminated or played.truncated:  # the expert finished within k steps: no prefix
                obs, info, _ = self._explored(self._base, options)
            else:
                obs, info = played.obs, played.info
        return self._features(obs, info), info

    def _explored(
        self, base: int | None, options: dict[str, Any] | None
    ) -> tuple[Any, dict[str, Any], np.random.Generator]:
        """Reset (seed `base`, or one drawn from the env's generator) and play the task's exploration
        expert; (obs, info, its generator) where it ends."""
        from sim_envs.experts.episode import play_expert

        obs, info = self.env.reset(seed=base, options=options)
        self._base = int(base) if base is not None else int(self.env.unwrapped.np_random.integers(2**31))
        rng = np.random.default_rng([self._base, 7])
        played = play_expert(self.env, self.spec_task.make_exploration(), obs, info, rng, 10**9)
        obs, info, self.exploration_steps = played.obs, played.info, played.steps
        if played.terminated or played.truncated:
            raise ExplorationError(
                f"the scripted exploration ended the episode after {self.exploration_steps} steps "
                f"(success {info['is_success']}, unstable {info['sim_unstable']}): expected it to "
                "leave steps for the agent; raise max_episode_steps or use start 'home'"
            )
        return obs, info, rng

    def step(self, action: np.ndarray) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(to_env_action(action))
        return self._features(obs, info), float(reward), terminated, truncated, info


def make_train_env(task: str, oracle: bool, start: str, reward_type: str = "dense") -> AgentObservation:
    """The task's Box-observation env with `reward_type`, wrapped for an agent."""
    import sim_envs

    env = sim_envs.get_task(task).make_env(reward_type=reward_type)
    return AgentObservation(env, oracle=oracle, explored_start=start == "explored")

"""Demonstrations for RMF-RL-IL and SQIL: the task's expert pair (exploration, then the oracle skill) rolled
out on seeds demo_seed, demo_seed + 1, ... (the recorder's convention: far below the evaluation seeds), each
successful episode kept as the agents see it: features (observation + previous applied action), the applied
actions in [-1, 1] and the env's rewards (`reward_type`). The same episodes `seq2seq-dataset record --seed
demo_seed` writes (same seeds, same experts)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lerobot_seq2seq.baselines.features import (
    ACTION_DIM,
    ACTION_SCALE,
    feature_dim,
    from_env_action,
    standardise,
)
from lerobot_seq2seq.baselines.replay import EpisodeReplay


class DemoError(RuntimeError):
    pass


def expert_episode(env: Any, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool, bool]:
    """One expert episode on `env` (a task env, any reward type; sim_envs' run_expert_episode, the
    recorder's loop): features (n + 1, D), agent actions (n, 6), rewards (n,), terminated, success."""
    from sim_envs.experts.episode import run_expert_episode

    rec = run_expert_episode(env, seed)
    # the agent's features of obs_0..obs_n (features.agent_features with oracle=False): the standardised
    # observation and the previous applied action (zeros at reset)
    states = np.concatenate([rec.states, rec.final_state[None]])  # (n + 1, 18)
    previous = np.concatenate([np.zeros((1, ACTION_DIM), np.float32), rec.actions])  # (n + 1, 6)
    feats = np.concatenate([standardise(states), previous / ACTION_SCALE], axis=1).astype(np.float32)
    return feats, from_env_action(rec.actions), rec.rewards, rec.terminated, rec.success


def expert_demos(task: str, n: int, seed: int = 0, reward_type: str = "dense") -> EpisodeReplay:
    """A replay holding n successful expert episodes (seeds from `seed` on; failed attempts skipped, at
    most 3 n + 10 attempts)."""
    import sim_envs

    env = sim_envs.get_task(task).make_env(reward_type=reward_type)
    max_steps = int(getattr(env.unwrapped, "max_episode_steps"))  # noqa: B009  (ImpedanceEnv's)
    replay = EpisodeReplay(n, max_steps, feature_dim(False), ACTION_DIM)
    attempts = 0
    try:
        while len(replay) < n:
            if attempts >= 3 * n + 10:
                raise DemoError(
                    f"{len(replay)} successful expert episodes in {attempts} attempts, expected {n}: is the "
                    f"expert of {task!r} working (seq2seq-eval --expert --env {task})?"
                )
            feats, actions, rewards, terminated, success = expert_episode(env, seed + attempts)
            attempts += 1
            if success:
                replay.add(feats, actions, rewards, terminated)
    finally:
        env.close()
    return replay

"""Episode replay for the recurrent agents: whole episodes, padded to the step limit, sampled uniformly
(Ni et al. 2021 train on whole histories from a zero initial memory, so a sample is an episode, not a
transition). Memory is fixed at construction: (capacity, T + 1, D) floats; the oldest episode is replaced
first.

Letters: N episodes held, T the step limit (max_episode_steps), L the longest episode of a batch, D the
agent's input width, A = 6 action."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class EpisodeBatch:
    obs: np.ndarray  # (B, L + 1, D) agent inputs o_0..o_L (padded with the last one)
    actions: np.ndarray  # (B, L, A) agent actions in [-1, 1]
    rewards: np.ndarray  # (B, L)
    terminals: np.ndarray  # (B, L) 1.0 where the step ended the episode by termination (not a time limit)
    mask: np.ndarray  # (B, L) 1.0 on real steps
    demo: np.ndarray  # (B,) 1.0 for demonstration episodes


class EpisodeReplay:
    def __init__(self, capacity: int, max_steps: int, obs_dim: int, action_dim: int) -> None:
        if capacity < 1 or max_steps < 1:
            raise ValueError(f"capacity={capacity}, max_steps={max_steps}: expected >= 1 episode and step")
        self.capacity, self.max_steps = capacity, max_steps
        self.obs = np.zeros((capacity, max_steps + 1, obs_dim), dtype=np.float32)  # (N, T + 1, D)
        self.actions = np.zeros((capacity, max_steps, action_dim), dtype=np.float32)  # (N, T, A)
        self.rewards = np.zeros((capacity, max_steps), dtype=np.float32)  # (N, T)
        self.terminals = np.zeros((capacity, max_steps), dtype=np.float32)  # (N, T)
        self.lengths = np.zeros(capacity, dtype=np.int64)  # (N,)
        self.size = 0
        self._next = 0
        self.steps_added = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: bool) -> None:
        """One episode: obs (n + 1, D) including the observation after its last step, actions (n, A),
        rewards (n,); `terminated`: its last step ended it by termination (success, blow-up), not a time
        limit (then it bootstraps)."""
        n = int(actions.shape[0])
        if not 1 <= n <= self.max_steps or obs.shape[0] != n + 1 or rewards.shape != (n,):
            raise ValueError(
                f"episode of obs {obs.shape}, actions {actions.shape}, rewards {rewards.shape}: expected "
                f"n + 1, n and n rows with 1 <= n <= {self.max_steps}"
            )
        i = self._next
        self.obs[i, : n + 1] = obs
        self.obs[i, n + 1 :] = obs[-1]
        self.actions[i, :n] = actions
        self.actions[i, n:] = 0.0
        self.rewards[i, :n] = rewards
        self.rewards[i, n:] = 0.0
        self.terminals[i] = 0.0
        self.terminals[i, n - 1] = float(terminated)
        self.lengths[i] = n
        self._next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.steps_added += n

    def state(self) -> dict[str, np.ndarray]:
        """The held episodes only (rows 0..size-1: the replay fills them in order before it wraps) and the
        counters, for np.savez; `load_state` restores them into a replay of the same shape."""
        n = self.size
        counters = np.array([self.size, self._next, self.steps_added], dtype=np.int64)
        held = {key: getattr(self, key)[:n] for key in ("obs", "actions", "rewards", "terminals", "lengths")}
        return {**held, "counters": counters}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        size, nxt, added = (int(v) for v in state["counters"])
        shape = (self.obs.shape[1], self.obs.shape[2], self.actions.shape[2])
        got = (state["obs"].shape[1], state["obs"].shape[2], state["actions"].shape[2])
        if size > self.capacity or got != shape:
            raise ValueError(
                f"replay state of {size} episodes (T + 1, D, A) = {got}: expected at most {self.capacity} "
                f"episodes of {shape}; was it saved by a run with another buffer_size or task?"
            )
        for key in ("obs", "actions", "rewards", "terminals", "lengths"):
            getattr(self, key)[:size] = state[key]
        self.size, self._next, self.steps_added = size, nxt, added

    def sample(self, rng: np.random.Generator, n: int, demo: bool = False) -> EpisodeBatch:
        """n episodes drawn uniformly (with replacement), cut to the longest of them."""
        if self.size == 0:
            raise ValueError("sample from an empty replay: add episodes first")
        idx = rng.integers(0, self.size, size=n)
        L = int(self.lengths[idx].max())
        mask = (np.arange(L)[None, :] < self.lengths[idx][:, None]).astype(np.float32)  # (B, L)
        return EpisodeBatch(
            obs=self.obs[idx, : L + 1],
            actions=self.actions[idx, :L],
            rewards=self.rewards[idx, :L],
            terminals=self.terminals[idx, :L],
            mask=mask,
            demo=np.full(n, float(demo), dtype=np.float32),
        )


def concat(a: EpisodeBatch, b: EpisodeBatch) -> EpisodeBatch:
    """Two batches as one, padded to the longer."""
    L = max(a.actions.shape[1], b.actions.shape[1])

    def pad(x: np.ndarray, length: int, edge: bool) -> np.ndarray:
        extra = length - x.shape[1]
        if extra == 0:
            return x
        widths = [(0, 0), (0, extra)] + [(0, 0)] * (x.ndim - 2)
        return np.pad(x, widths, mode="edge" if edge else "constant")

    return EpisodeBatch(
        obs=np.concatenate([pad(a.obs, L + 1, True), pad(b.obs, L + 1, True)]),
        actions=np.concatenate([pad(a.actions, L, False), pad(b.actions, L, False)]),
        rewards=np.concatenate([pad(a.rewards, L, False), pad(b.rewards, L, False)]),
        terminals=np.concatenate([pad(a.terminals, L, False), pad(b.terminals, L, False)]),
        mask=np.concatenate([pad(a.mask, L, False), pad(b.mask, L, False)]),
        demo=np.concatenate([a.demo, b.demo]),
    )

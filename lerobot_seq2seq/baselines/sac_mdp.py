"""SAC-MDP on stable-baselines3: SAC (MLP actor and critics) observing the hidden state e beside the 18-D
observation, the paper's expert. SB3's own SAC, replay buffer and vector envs (DummyVecEnv: the envs step
in turn in this process; with 2 cores a subprocess per env only adds copies)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from dataset_tools.optional import import_optional
from lerobot_seq2seq.baselines.config import RLConfig
from lerobot_seq2seq.baselines.envs import make_train_env

SB3_FILE = "sb3_sac.zip"
SB3_STATE = "sb3_sac_full.zip"
SB3_REPLAY = "sb3_replay_buffer.pkl"


def train_frequency(updates_per_step: float, n_envs: int) -> tuple[int, int]:
    """(train_freq in vector steps, gradient_steps) giving `updates_per_step` updates per interaction step
    with n_envs envs: one vector step is n_envs interaction steps."""
    per_vec_step = updates_per_step * n_envs
    if per_vec_step >= 1.0:
        return 1, round(per_vec_step)
    return max(1, round(1.0 / per_vec_step)), 1


class SB3SacAgent:
    """SB3 SAC on n_envs training envs (features: 18-D + e, start "explored" by default)."""

    def __init__(self, cfg: RLConfig) -> None:
        SAC = import_optional("stable_baselines3", "the SAC-MDP baseline").SAC
        DummyVecEnv = import_optional("stable_baselines3.common.vec_env", "the SAC-MDP baseline").DummyVecEnv

        self.cfg = cfg
        start, task, reward = cfg.start_mode, cfg.task, cfg.reward_type

        def make() -> gym.Env:
            return make_train_env(task, oracle=True, start=start, reward_type=reward)

        fns = [make] * cfg.n_envs
        self.vec = DummyVecEnv(fns)
        self.vec.seed(cfg.seed * 1000)  # env i: seed*1000 + i for its first reset, then its own stream
        freq, grad_steps = train_frequency(cfg.updates_per_step, cfg.n_envs)
        self.model = SAC(
            "MlpPolicy",
            self.vec,
            learning_rate=cfg.lr,
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size,
            tau=cfg.tau,
            gamma=cfg.gamma,
            train_freq=(freq, "step"),
            gradient_steps=grad_steps,
            policy_kwargs={"net_arch": [cfg.hidden, cfg.hidden]},
            seed=cfg.seed,
            device="cpu",
            verbose=0,
        )

    @property
    def steps(self) -> int:
        return int(self.model.num_timesteps)

    @property
    def train_envs(self) -> list[Any]:
        """The wrapped training envs (envs.AgentObservation), in the vector env's order."""
        return list(self.vec.envs)

    def learn(self, steps: int, callback: Any = None) -> None:
        self.model.learn(
            total_timesteps=steps, reset_num_timesteps=False, progress_bar=False, callback=callback
        )

    def save_state(self, folder: Path) -> None:
        """Everything training needs to go on (resume.py): SB3's whole model (its optimisers included) and
        its replay buffer. The episodes in flight are not kept (a resumed run starts new ones)."""
        import torch

        self.model.save(folder / SB3_STATE)
        self.model.save_replay_buffer(folder / SB3_REPLAY)
        torch.save({"torch_rng": torch.get_rng_state()}, folder / "torch_rng.pt")

    def load_state(self, folder: Path, env_seed: int) -> None:
        """Restore `save_state`'s folder; the envs start new episodes from seeds env_seed + i."""
        import torch

        SAC = import_optional("stable_baselines3", "the SAC-MDP baseline").SAC
        self.model = SAC.load(folder / SB3_STATE, env=self.vec, device="cpu")
        self.model.load_replay_buffer(folder / SB3_REPLAY)
        torch.set_rng_state(torch.load(folder / "torch_rng.pt", weights_only=True)["torch_rng"])
        self.vec.seed(env_seed)  # applied at the reset SB3 does when learn() finds no last observation

    def save(self, folder: Path) -> None:
        self.model.save(folder / SB3_FILE, exclude=["replay_buffer"])


def load_sb3(folder: Path) -> Any:
    """The SB3 SAC of a checkpoint folder (policy only, on the CPU)."""
    SAC = import_optional("stable_baselines3", "a SAC-MDP checkpoint").SAC
    return SAC.load(folder / SB3_FILE, device="cpu")

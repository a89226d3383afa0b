"""Recurrent SAC / TD3 over the observation-action history (RMF-RL, Ni et al. 2021), with the two
imitation variants of the paper: a Q-filtered behaviour-cloning term on demonstrations (RMF-RL-IL, Nair
et al. 2018) and SQIL (Reddy et al. 2019: reward 1 on demonstration steps, 0 on the agent's).

Written by hand: stable-baselines3 / sb3-contrib have no recurrent off-policy agent, and skrl's SAC_RNN /
TD3_RNN feed the critics the policy's stored hidden states and start the next-state sequence from the
current state's hidden state, which is not this method (docs/rl_baselines.md says more).

Training, per update: B whole episodes (uniform from the agent's replay; rmf_il_* and sqil also draw a
`demo_fraction` of them from the demonstrations' replay), each encoder run over the whole sequence from a
zero memory, losses masked to the real steps:
  critic: (Q_i(h_t, a_t) - y_t)^2, y_t = r_t + gamma (1 - d_t) [min_i Q'_i(h'_{t+1}, a'_{t+1}) - alpha log pi]
          (TD3: a' from the target actor plus clipped noise, no entropy term);
  actor:  alpha log pi(a|h_t) - min_i Q_i(h_t, a)  (TD3: -Q_1, every policy_delay updates)
          + bc_weight * mean over demo steps where Q(h, a_demo) > Q(h, pi(h)) of |pi(h) - a_demo|^2;
  alpha:  tuned to the target entropy -6 (SAC).
SQIL replaces r_t by 1 on demonstration episodes and 0 on the agent's.

Letters: B episodes, L steps, D agent input, H memory, A = 6 action, N envs collecting together.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from torch import nn

from lerobot_seq2seq.baselines.config import RLConfig
from lerobot_seq2seq.baselines.features import ACTION_DIM
from lerobot_seq2seq.baselines.networks import RecurrentActor, RecurrentCritic
from lerobot_seq2seq.baselines.replay import EpisodeBatch, EpisodeReplay, concat

AGENT_STATE: Final = "agent_state.pt"
REPLAY_STATE: Final = "replay.npz"
COUNTERS: Final = "counters.json"


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.mul_(1.0 - tau).add_(s, alpha=tau)


def build_actor(cfg: RLConfig, d_in: int) -> RecurrentActor:
    return RecurrentActor(d_in, cfg.rnn_hidden, cfg.hidden, ACTION_DIM, stochastic=cfg.spec.algo == "sac")


@dataclass
class _Running:
    """The episode an env is in: inputs o_0..o_t, actions, rewards so far."""

    obs: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)


class RecurrentAgent:
    """Collects with N envs, learns as the module docstring says. `envs`: wrapped training envs
    (envs.AgentObservation, recurrent features); `demos`: a replay of demonstration episodes (bc / sqil)."""

    def __init__(self, cfg: RLConfig, envs: list[Any], demos: EpisodeReplay | None = None) -> None:
        if cfg.spec.uses_demos and (demos is None or len(demos) == 0):
            raise ValueError(f"method {cfg.method} learns from demonstrations: pass a non-empty demo replay")
        torch.manual_seed(cfg.seed)
        self.cfg, self.envs, self.demos = cfg, envs, demos
        self.rng = np.random.default_rng([cfg.seed, 1])
        d_in = int(envs[0].observation_space.shape[0])
        self.max_steps = int(envs[0].unwrapped.max_episode_steps)
        self.actor = build_actor(cfg, d_in)
        self.critic = RecurrentCritic(d_in, cfg.rnn_hidden, cfg.hidden, ACTION_DIM)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)  # TD3 only
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.lr)
        self.target_entropy = -float(ACTION_DIM)
        self.replay = EpisodeReplay(
            max(1, cfg.buffer_size // self.max_steps), self.max_steps, d_in, ACTION_DIM
        )
        self.steps = 0  # interaction steps so far
        self.updates = 0
        self.episodes = 0
        self._credit = 0.0
        # the seed of each env's next reset (its first after the start or a resume; then its own stream)
        self._seeds: list[int | None] = [cfg.seed * 1000 + i for i in range(len(envs))]
        self._running: list[_Running] = []
        self._memory: torch.Tensor | None = None  # (1, N, H) the actor's memory in each env
        self._obs: np.ndarray | None = None  # (N, D)
        self.last_losses: dict[str, float] = {}

    @property
    def train_envs(self) -> list[Any]:
        """The wrapped training envs (envs.AgentObservation)."""
        return list(self.envs)

    # ---- acting ---------------------------------------------------------------------------------------
    def _reset_env(self, i: int) -> np.ndarray:
        seed, self._seeds[i] = self._seeds[i], None
        obs, _ = self.envs[i].reset(seed=seed)
        self._running[i] = _Running(obs=[np.asarray(obs, dtype=np.float32)])
        return np.asarray(obs, dtype=np.float32)

    def _start(self) -> None:
        n = len(self.envs)
        self._running = [_Running() for _ in range(n)]
        self._obs = np.stack([self._reset_env(i) for i in range(n)])  # (N, D)
        self._memory = torch.zeros(1, n, self.cfg.rnn_hidden)

    @torch.no_grad()
    def _explore_actions(self) -> np.ndarray:
        assert self._obs is not None
        x = torch.from_numpy(self._obs)[:, None]  # (N, 1, D)
        h, self._memory = self.actor.encoder(x, self._memory)  # (N, 1, H), (1, N, H)
        if self.steps < self.cfg.learning_starts:
            return self.rng.uniform(-1.0, 1.0, size=(len(self.envs), ACTION_DIM)).astype(np.float32)
        if self.actor.stochastic:
            a = self.actor.sample(h[:, 0])[0]  # (N, A)
        else:
            a = self.actor.mean_action(h[:, 0])
            a = a + self.cfg.exploration_noise * torch.randn_like(a)
        return a.clamp(-1.0, 1.0).numpy().astype(np.float32)  # (N, A)

    def learn(self, steps: int, callback: Callable[[RecurrentAgent], None] | None = None) -> None:
        """Collect `steps` more interaction steps (all envs together), updating as configured."""
        if self._obs is None:
            self._start()
        assert self._obs is not None and self._memory is not None
        target = self.steps + steps
        while self.steps < target:
            actions = self._explore_actions()  # (N, A)
            for i, env in enumerate(self.envs):
                obs, reward, terminated, truncated, _ = env.step(actions[i])
                run = self._running[i]
                run.actions.append(actions[i])
                run.rewards.append(float(reward))
                run.obs.append(np.asarray(obs, dtype=np.float32))
                self.steps += 1
                if terminated or truncated:
                    self.replay.add(
                        np.stack(run.obs),
                        np.stack(run.actions),
                        np.asarray(run.rewards, np.float32),
                        terminated,
                    )
                    self.episodes += 1
                    self._obs[i] = self._reset_env(i)
                    self._memory[:, i] = 0.0
                else:
                    self._obs[i] = run.obs[-1]
            if self.steps >= self.cfg.learning_starts and len(self.replay) > 0:
                self._credit += len(self.envs) * self.cfg.updates_per_step
                while self._credit >= 1.0:
                    self.update()
                    self._credit -= 1.0
            if callback is not None:
                callback(self)

    # ---- learning -------------------------------------------------------------------------------------
    def _batch(self) -> EpisodeBatch:
        cfg = self.cfg
        if self.demos is None or not cfg.spec.uses_demos:
            return self.replay.sample(self.rng, cfg.batch_episodes)
        n_demo = max(1, round(cfg.demo_fraction * cfg.batch_episodes))
        n_agent = max(1, cfg.batch_episodes - n_demo)
        return concat(self.replay.sample(self.rng, n_agent), self.demos.sample(self.rng, n_demo, demo=True))

    def update(self) -> dict[str, float]:
        """One gradient update of the critic (and of the actor, alpha, targets when due)."""
        cfg, spec = self.cfg, self.cfg.spec
        b = self._batch()
        obs = torch.from_numpy(b.obs)  # (B, L + 1, D)
        act = torch.from_numpy(b.actions)  # (B, L, A)
        mask = torch.from_numpy(b.mask)  # (B, L)
        term = torch.from_numpy(b.terminals)  # (B, L)
        demo = torch.from_numpy(b.demo)[:, None].expand_as(mask)  # (B, L)
        rew = demo * mask if spec.sqil else torch.from_numpy(b.rewards)  # (B, L)
        n_real = mask.sum().clamp_min(1.0)
        alpha = self.log_alpha.exp().detach()

        h_pi, _ = self.actor.encoder(obs)  # (B, L + 1, H)
        with torch.no_grad():
            h_targ, _ = self.critic_target.encoder(obs)  # (B, L + 1, H)
            if spec.algo == "sac":
                a_next, logp_next = self.actor.sample(h_pi[:, 1:].detach())  # (B, L, A), (B, L)
                q1t, q2t = self.critic_target.q(h_targ[:, 1:], a_next)
                v_next = torch.min(q1t, q2t) - alpha * logp_next
            else:
                h_at, _ = self.actor_target.encoder(obs)
                noise = (cfg.policy_noise * torch.randn_like(act)).clamp(-cfg.noise_clip, cfg.noise_clip)
                a_next = (self.actor_target.mean_action(h_at[:, 1:]) + noise).clamp(-1.0, 1.0)
                q1t, q2t = self.critic_target.q(h_targ[:, 1:], a_next)
                v_next = torch.min(q1t, q2t)
            y = rew + cfg.gamma * (1.0 - term) * v_next  # (B, L)

        h_q, _ = self.critic.encoder(obs)  # (B, L + 1, H)
        q1, q2 = self.critic.q(h_q[:, :-1], act)  # (B, L) each
        critic_loss = (((q1 - y) ** 2 + (q2 - y) ** 2) * mask).sum() / n_real
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        losses = {"critic": critic_loss.item()}

        self.updates += 1
        if spec.algo == "sac" or self.updates % cfg.policy_delay == 0:
            h_c = h_q[:, :-1].detach()  # (B, L, H): the critic's memory, no gradient into its encoder
            h_a = h_pi[:, :-1]
            if spec.algo == "sac":
                a_pi, logp = self.actor.sample(h_a)  # (B, L, A), (B, L)
                q1p, q2p = self.critic.q(h_c, a_pi)
                rl = alpha * logp - torch.min(q1p, q2p)
            else:
                a_pi = self.actor.mean_action(h_a)
                rl = -self.critic.q(h_c, a_pi)[0]
            actor_loss = (rl * mask).sum() / n_real
            if spec.bc:
                a_mean = self.actor.mean_action(h_a)  # (B, L, A)
                with torch.no_grad():  # Q-filter (Nair et al.): clone only where the demo action is better
                    q_demo = torch.min(*self.critic.q(h_c, act))
                    q_pol = torch.min(*self.critic.q(h_c, a_mean))
                    better = (q_demo > q_pol).float() if cfg.q_filter else torch.ones_like(q_demo)
                    keep = demo * mask * better  # (B, L)
                bc = (((a_mean - act) ** 2).sum(-1) * keep).sum() / (demo * mask).sum().clamp_min(1.0)
                actor_loss = actor_loss + cfg.bc_weight * bc
                losses["bc"] = bc.item()
                losses["q_filter"] = (keep.sum() / (demo * mask).sum().clamp_min(1.0)).item()
            self.actor_opt.zero_grad()
            actor_loss.backward()
            self.actor_opt.step()
            losses["actor"] = actor_loss.item()
            if spec.algo == "sac":
                alpha_loss = -(self.log_alpha * ((logp.detach() + self.target_entropy) * mask).sum() / n_real)
                self.alpha_opt.zero_grad()
                alpha_loss.backward()
                self.alpha_opt.step()
                losses["alpha"] = self.log_alpha.exp().item()
            else:
                soft_update(self.actor_target, self.actor, cfg.tau)
            soft_update(self.critic_target, self.critic, cfg.tau)
        self.last_losses = losses
        return losses

    # ---- checkpoint and resume -------------------------------------------------------------------------
    _MODULES = ("actor", "critic", "critic_target", "actor_target")
    _OPTIMS = ("actor_opt", "critic_opt", "alpha_opt")

    def save_state(self, folder: Path) -> None:
        """Everything training needs to go on (resume.py): networks, optimisers, alpha, counters, the
        generators and the replay. The episodes in flight are not kept (a resumed run starts new ones)."""
        tensors = {f"{n}.{k}": v for n in self._MODULES for k, v in getattr(self, n).state_dict().items()}
        torch.save(
            {
                "modules": tensors,
                "optims": {n: getattr(self, n).state_dict() for n in self._OPTIMS},
                "log_alpha": self.log_alpha.detach().clone(),
                "torch_rng": torch.get_rng_state(),
            },
            folder / AGENT_STATE,
        )
        np.savez(folder / REPLAY_STATE, allow_pickle=False, **self.replay.state())
        counters = {"steps": self.steps, "updates": self.updates, "episodes": self.episodes}
        state = {**counters, "credit": self._credit, "rng": self.rng.bit_generator.state}
        (folder / COUNTERS).write_text(json.dumps(state))

    def load_state(self, folder: Path, env_seed: int) -> None:
        """Restore `save_state`'s folder; the envs start new episodes from seeds env_seed + i."""
        blob = torch.load(folder / AGENT_STATE, weights_only=True)
        for n in self._MODULES:
            prefix = f"{n}."
            getattr(self, n).load_state_dict(
                {k[len(prefix) :]: v for k, v in blob["modules"].items() if k.startswith(prefix)}
            )
        for n in self._OPTIMS:
            getattr(self, n).load_state_dict(blob["optims"][n])
        with torch.no_grad():
            self.log_alpha.copy_(blob["log_alpha"])
        torch.set_rng_state(blob["torch_rng"])
        with np.load(folder / REPLAY_STATE) as z:
            self.replay.load_state({k: z[k] for k in z.files})
        c = json.loads((folder / COUNTERS).read_text())
        self.steps, self.updates, self.episodes, self._credit = (
            c["steps"],
            c["updates"],
            c["episodes"],
            c["credit"],
        )
        self.rng.bit_generator.state = c["rng"]
        self._seeds = [env_seed + i for i in range(len(self.envs))]
        self._obs = self._memory = None  # learn() starts new episodes

    # ---- checkpoint -----------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, torch.Tensor]:
        """Every network's weights under one flat namespace (actor.*, critic.*, ..., log_alpha)."""
        out: dict[str, torch.Tensor] = {"log_alpha": self.log_alpha.detach().clone()}
        for name in ("actor", "critic", "critic_target", "actor_target"):
            for k, v in getattr(self, name).state_dict().items():
                out[f"{name}.{k}"] = v.detach().clone()
        return out

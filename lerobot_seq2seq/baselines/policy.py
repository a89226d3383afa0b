"""RL checkpoints: one folder per agent, marked by `rl_agent.json`, loaded by one call (`load_agent`) and
driven by the evaluation harness like every other policy (`RLPolicy` is a `harness.rollout.BatchPolicy`;
`harness.checkpoints.load_policy`, and so `seq2seq-eval --policy.path <folder>`, builds it when the marker
is there), or by the recorder as a skill expert (`RLSkillExpert`, the `sim_envs.experts.Expert` protocol).

Folder: rl_agent.json (format, method, task, the run's RLConfig, steps) + the weights: agent.safetensors
(the recurrent agents, hand-written) or sb3_sac.zip (SAC-MDP, stable-baselines3).

Letters: B envs, D agent input, H memory, A = 6 action.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from safetensors.torch import load_file, save_file

import sim_envs
from lerobot_seq2seq.baselines.config import RLConfig
from lerobot_seq2seq.baselines.features import agent_features, feature_dim, to_env_action
from lerobot_seq2seq.baselines.recurrent import build_actor
from lerobot_seq2seq.baselines.sac_mdp import SB3SacAgent, load_sb3  # stable-baselines3: imported in there
from lerobot_seq2seq.harness.checkpoints import RL_MARKER, CheckpointError, is_rl_checkpoint

FORMAT: Final = "seq2seq-rl"
WEIGHTS: Final = "agent.safetensors"
VERSION: Final = 1


def save_checkpoint(folder: str | Path, cfg: RLConfig, agent: Any, steps: int, extra: dict[str, Any]) -> Path:
    """Write the agent's weights and the marker into `folder` (replaced whole: weights first, marker
    last, so a folder with a marker always has its weights)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / RL_MARKER).unlink(missing_ok=True)
    if isinstance(agent, SB3SacAgent):
        agent.save(folder)
        library = "stable-baselines3"
    else:
        save_file({k: v.contiguous() for k, v in agent.state_dict().items()}, str(folder / WEIGHTS))
        library = "torch (lerobot_seq2seq.baselines.recurrent)"
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "method": cfg.method,
        "label": cfg.spec.label,
        "task": cfg.task,
        "start": cfg.start_mode,
        "library": library,
        "interaction_steps": int(steps),
        "config": asdict(cfg),
        **extra,
    }
    (folder / RL_MARKER).write_text(json.dumps(meta, indent=2))
    return folder


@dataclass
class LoadedAgent:
    """A checkpoint's acting part: `step(x (B, D), memory) -> (actions (B, A) in [-1, 1], memory)`,
    deterministic (the mean action); `initial_memory(B)`; `reset_memory(memory, i)` zeroes env i's."""

    cfg: RLConfig
    meta: dict[str, Any]
    step: Callable[[np.ndarray, Any], tuple[np.ndarray, Any]]
    initial_memory: Callable[[int], Any]
    reset_memory: Callable[[Any, int], None]

    @property
    def oracle(self) -> bool:
        return self.cfg.spec.oracle

    @property
    def name(self) -> str:
        return f"{self.cfg.spec.label}:{self.meta.get('interaction_steps', '?')} steps"


def load_agent(path: str | Path) -> LoadedAgent:
    """The agent saved in `path` (a folder with rl_agent.json)."""
    folder = Path(path)
    if not is_rl_checkpoint(folder):
        raise CheckpointError(
            f"{folder} has no {RL_MARKER}, expected an RL checkpoint folder written by seq2seq-rl"
        )
    meta = json.loads((folder / RL_MARKER).read_text())
    if meta.get("format") != FORMAT or int(meta.get("version", -1)) > VERSION:
        raise CheckpointError(
            f"{folder / RL_MARKER}: format {meta.get('format')!r} version {meta.get('version')!r}, expected "
            f"{FORMAT!r} version <= {VERSION}: was it written by a newer seq2seq-rl?"
        )
    cfg = RLConfig(**meta["config"])
    if not cfg.spec.recurrent:
        model = load_sb3(folder)

        def mlp_step(x: np.ndarray, memory: Any) -> tuple[np.ndarray, Any]:
            action, _ = model.predict(x, deterministic=True)
            return np.asarray(action, dtype=np.float32), memory

        return LoadedAgent(cfg, meta, mlp_step, lambda n: None, lambda m, i: None)

    actor = build_actor(cfg, feature_dim(cfg.spec.oracle))
    weights = load_file(str(folder / WEIGHTS))
    actor.load_state_dict({k.removeprefix("actor."): v for k, v in weights.items() if k.startswith("actor.")})
    actor.eval()

    @torch.no_grad()
    def gru_step(x: np.ndarray, memory: torch.Tensor) -> tuple[np.ndarray, torch.Tensor]:
        h, memory = actor.encoder(
            torch.from_numpy(np.asarray(x, dtype=np.float32))[:, None], memory
        )  # (B, 1, H)
        return actor.mean_action(h[:, 0]).numpy().astype(np.float32), memory  # (B, A)

    def zero(memory: torch.Tensor, i: int) -> None:
        memory[:, i] = 0.0

    return LoadedAgent(cfg, meta, gru_step, lambda n: torch.zeros(1, n, cfg.rnn_hidden), zero)


class RLPolicy:
    """An RL agent as a `BatchPolicy` of the evaluation harness. Start "explored": each env first plays the
    task's exploration expert (rng [seed, 7], as the harness's expert and the training envs draw it), then
    the agent from a zero memory; start "home": the agent from the first step."""

    def __init__(self, agent: LoadedAgent, task: str | None = None) -> None:
        self.agent = agent
        self.task = sim_envs.get_task(task or agent.cfg.task)
        if self.task.name != agent.cfg.task:
            raise CheckpointError(
                f"the agent was trained on {agent.cfg.task!r}, not on {self.task.name!r}: evaluate it with "
                f"--env {agent.cfg.task}"
            )
        self.name = agent.name
        self.explored = agent.cfg.start_mode == "explored"
        self._explorers: list[Any] = []
        self._memory: Any = None

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        self._memory = self.agent.initial_memory(len(seeds))
        self._explorers = []
        if self.explored:
            for i, s in enumerate(seeds):
                expert = self.task.make_exploration()
                expert.reset(obs[i], infos[i], np.random.default_rng([int(s), 7]))
                self._explorers.append(expert)

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        t = self.task
        x = np.stack(
            [
                agent_features(obs[i], infos[i], self.agent.oracle, t.hidden_low, t.hidden_high)
                for i in range(len(obs))
            ]
        )  # (B, D)
        exploring = [bool(self._explorers) and not self._explorers[i].done for i in range(len(obs))]
        actions, self._memory = self.agent.step(x, self._memory)  # (B, A)
        out = to_env_action(actions)  # (B, 6)
        for i, e in enumerate(exploring):
            if e:
                out[i] = self._explorers[i].act(obs[i], infos[i])
                self.agent.reset_memory(self._memory, i)  # the agent's memory starts after the exploration
        return out


class RLSkillExpert:
    """The agent as a skill `Expert` (sim_envs.experts.base): reset at the start of the skill phase, then
    one agent action per step, `max_steps` of them at most (the recorder stops earlier at success)."""

    def __init__(self, agent: LoadedAgent, max_steps: int = 70) -> None:
        self.agent, self.max_steps = agent, max_steps
        self.task = sim_envs.get_task(agent.cfg.task)
        self._t = max_steps
        self._memory: Any = None

    def reset(self, obs: np.ndarray, info: dict[str, Any], rng: np.random.Generator) -> None:
        self._memory = self.agent.initial_memory(1)
        self._t = 0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if self.done:
            raise RuntimeError("RLSkillExpert.act called after done; call reset first")
        t = self.task
        x = agent_features(obs, info, self.agent.oracle, t.hidden_low, t.hidden_high)[None]  # (1, D)
        action, self._memory = self.agent.step(x, self._memory)
        self._t += 1
        return to_env_action(action[0])

    @property
    def done(self) -> bool:
        return self._t >= self.max_steps

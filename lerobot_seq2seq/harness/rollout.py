"""The rollout harness: what every evaluation, experiment and baseline drives, and how.

It owns the `BatchPolicy` protocol (B envs stepping together), the seeded vector envs of a task
(`make_env_config`, `make_vector_env`: the env lerobot-eval makes, state-only), the rollout loop
(`run_episodes` -> one `EpisodeResult` per seed) and its `summarize`, the scripted expert and the
touch-ablation policies (`ExpertPolicy`, `ZeroWrench`), the held-out seed convention and its checks against a
training dataset (`eval_seeds`, `recorded_seeds`, `check_disjoint`, `check_task`), and the run-time
settings of a policy config (`parse_overrides`, `override_config`). `EvalError` is the error of an
evaluation that cannot run as asked.

Episodes run in waves of `vec.num_envs` envs: every env of a wave is reset with its own seed, the wave steps
until all its envs are done, envs that finished are masked out (their later steps are ignored, as in
lerobot-eval's rollout; an env's last step is read from `final_info`), then the next wave starts with
`policy.reset()`. A wave is always full, as in lerobot-eval, and the extra episodes of the last wave are
dropped. Episode j (0-based) of `--seed seed` has seed `EVAL_SEED_BASE + seed + j`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from functools import partial
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from dataset_tools import schema
from lerobot_seq2seq.harness.tasks import recorded_task, task_spec
from lerobot_seq2seq.scripts.stats import SuccessRate, mean_or_nan
from sim_envs.randomization import parse as parse_randomization
from sim_envs.tasks import TaskSpec, get_task, make_registered_env

EXPERT = "expert"  # --policy.path expert: the task's scripted exploration + oracle skill pair


class EvalError(RuntimeError):
    """An evaluation that cannot run as asked; the message says what to change."""


# ── seeds ────────────────────────────────────────────────────────────────────────────────────────────────


def eval_seeds(seed: int, n: int) -> list[int]:
    """Seeds of evaluation episodes 0..n-1 for `--seed seed`."""
    if seed < 0:
        raise EvalError(f"--seed {seed}, expected >= 0 (evaluation seeds are EVAL_SEED_BASE + seed + j)")
    return [schema.EVAL_SEED_BASE + seed + j for j in range(n)]


def recorded_seeds(root: str | Path) -> set[int]:
    """Every seed the dataset at `root` was recorded from: the episodes' seeds, plus the whole attempt range
    [seed, seed + attempts) of `record` (failed expert attempts included)."""
    root = Path(root)
    seeds = {int(r["seed"]) for r in schema.read_episode_sidecar(root) if r.get("seed") is not None}
    info_path = root / schema.DATASET_SIDECAR
    if info_path.is_file():
        info = json.loads(info_path.read_text())
        if info.get("seed") is not None and info.get("attempts") is not None:
            seeds.update(range(int(info["seed"]), int(info["seed"]) + int(info["attempts"])))
    return seeds


def check_task(env: str, policy_path: str, dataset_root: str | Path) -> None:
    """Raise EvalError when the checkpoint's training dataset was recorded on another task than `env`."""
    trained_on = recorded_task(dataset_root)
    if trained_on is not None and trained_on != env:
        raise EvalError(
            f"{policy_path} was trained on {trained_on} (its dataset {dataset_root}), not on --env {env}: "
            f"pass --env {trained_on}, or --no-seed-check to evaluate it on another task anyway"
        )


def check_disjoint(seeds: Sequence[int], dataset_root: str | Path) -> None:
    """Raise EvalError if any evaluation seed was used to record the dataset at `dataset_root`."""
    root = Path(dataset_root)
    if not root.is_dir():
        raise EvalError(
            f"training dataset {root} not found, expected a dataset folder to check the evaluation seeds "
            "against: pass --dataset-root with its location, or --no-seed-check to skip the check"
        )
    overlap = sorted(set(seeds) & recorded_seeds(root))
    if overlap:
        shown = ", ".join(map(str, overlap[:5])) + (", ..." if len(overlap) > 5 else "")
        used = recorded_seeds(root)
        free = max(max(used) + 1 - schema.EVAL_SEED_BASE, 0)
        raise EvalError(
            f"{len(overlap)} evaluation seed(s) ({shown}) were used to record the training dataset {root}: "
            f"evaluation episodes must be held out; pass --seed {free} or higher"
        )


# ── policies served through the harness ─────────────────────────────────────────────────────────────────


class BatchPolicy(Protocol):
    """What the harness drives: B envs stepping together."""

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Start of a wave: obs (B, 18), one info dict per env, the envs' seeds."""

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        """Actions (B, 6) for obs (B, 18)."""


def override_config(cfg: Any, overrides: dict[str, Any]) -> Any:
    """`cfg` (a policy config dataclass) with `overrides` set, validated again (its __post_init__); every
    unknown key named at once. Values: JSON (1, 0.5, true, [1, 2]) or plain strings."""
    names = {f.name for f in fields(cfg)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise EvalError(
            f"--policy.set {', '.join(unknown)}: not fields of the checkpoint's {type(cfg).__name__}; "
            f"expected some of {', '.join(sorted(names))}"
        )
    try:
        return replace(cfg, **overrides)
    except (ValueError, TypeError) as exc:
        raise EvalError(f"--policy.set {overrides}: {exc}") from None


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """["observation_latency_steps=1", ...] -> {"observation_latency_steps": 1, ...} (JSON values, or
    strings); every malformed item named at once."""
    out: dict[str, Any] = {}
    bad = [item for item in items if "=" not in item or not item.partition("=")[0]]
    if bad:
        raise EvalError(f"--policy.set {', '.join(map(repr, bad))}: expected KEY=VALUE")
    for item in items:
        key, _, text = item.partition("=")
        try:
            out[key] = json.loads(text)
        except json.JSONDecodeError:
            out[key] = text
    return out


@dataclass
class _ExpertSlot:
    seed: int
    rng: np.random.Generator
    experts: list[Any]
    phase: int = 0


class ExpertPolicy:
    """The task's exploration expert then its oracle skill in every env, as `run_expert_episode` runs them
    (same rng stream per seed), then zero actions (hold) once the skill is done. The skill reads the oracle
    info["hidden_state"]: this is the upper reference, not a deployable policy. `blind=True` plays the skill
    planned at the nominal pose instead (the floor a policy that ignores touch gets)."""

    name = EXPERT

    def __init__(self, env_name: str = "door_open", make_experts: Any = None, blind: bool = False) -> None:
        spec = task_spec(env_name)
        skill = spec.make_blind_skill if blind else spec.make_skill
        self.make_experts = make_experts or (lambda: [spec.make_exploration(), skill()])
        self.name = "blind" if blind else EXPERT
        self.slots: list[_ExpertSlot] = []

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        self.slots = []
        for i, s in enumerate(seeds):
            slot = _ExpertSlot(int(s), np.random.default_rng([int(s), 7]), list(self.make_experts()))
            slot.experts[0].reset(obs[i], infos[i], slot.rng)
            self.slots.append(slot)

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        out = np.zeros((len(self.slots), schema.ACTION_DIM), dtype=np.float32)  # (B, 6)
        for i, slot in enumerate(self.slots):
            while slot.phase < len(slot.experts) and slot.experts[slot.phase].done:
                slot.phase += 1
                if slot.phase < len(slot.experts):
                    slot.experts[slot.phase].reset(obs[i], infos[i], slot.rng)
            if slot.phase < len(slot.experts):
                out[i] = slot.experts[slot.phase].act(obs[i], infos[i])
        return out


class ZeroWrench:
    """Touch ablation: `policy` is driven with observations whose wrench channels (observation.state[0:6],
    force and torque) are zero; pose and velocity are passed unchanged, and so are the infos (the expert's
    oracle reads its hidden state there, and ignores the observations). The env itself is not changed."""

    def __init__(self, policy: BatchPolicy) -> None:
        self.policy = policy
        self.name = f"{getattr(policy, 'name', type(policy).__name__)} (wrench zeroed)"

    @staticmethod
    def ablate(obs: np.ndarray) -> np.ndarray:
        """A copy of obs (B, 18) with the wrench (B, 0:6) set to zero; the caller's array is untouched."""
        out = np.array(obs, dtype=np.float32, copy=True)  # (B, 18)
        out[:, schema.WRENCH_SLICE] = 0.0
        return out

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        self.policy.reset(seeds, self.ablate(obs), infos)

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        return self.policy.act(self.ablate(obs), infos)


# ── the harness ─────────────────────────────────────────────────────────────────────────────────────────


@dataclass
class EpisodeResult:
    episode_index: int
    seed: int
    hidden_state: list[float]
    success: bool
    steps: int
    success_step: int | None  # 1-based control step at which the door counted as open
    sim_time_s: float  # steps x control_dt
    wall_time_s: float  # from the wave's start to this env's last step (envs of a wave step together)
    mean_contact_force: float  # N, mean of |f_ext| over the episode's steps
    peak_contact_force: float  # N
    sim_unstable: bool
    metrics: dict[str, float]  # the task's metrics (TaskSpec.metrics), e.g. {"final_hinge_angle": 1.0}


def _split_info(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Vector-env info (dict of arrays, `_key` masks) -> one dict per env. An env that finished at this step
    (same-step autoreset, as LeRobot makes its envs) reports its last step in `final_info`; that is what is
    returned for it, not the info of the episode it was reset into."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for k, v in info.items():
        if k.startswith("_") or k in ("final_info", "final_obs"):
            continue
        for i in range(n):
            out[i][k] = v[i]
    final, mask = info.get("final_info"), info.get("_final_info")
    if final is not None and mask is not None:
        for i in np.flatnonzero(np.asarray(mask)).tolist():
            out[i] = {k: v[i] for k, v in final.items() if not k.startswith("_")}
    return out


def make_env_config(env_name: str, randomize: str = "off") -> Any:
    """The task's LeRobot EnvConfig (registered by the plugin for every task of the registry), with the
    sensor and dynamics randomization `randomize` (sim_envs.randomization: "off", "realistic", factors)."""
    # LeRobot (seconds to import) only when an env is made, so that a command's --help stays fast
    from lerobot.envs.configs import EnvConfig  # noqa: PLC0415

    import lerobot_policy_seq2seq  # noqa: F401, PLC0415  registers the env configs (imports LeRobot)

    spec = task_spec(env_name)
    try:
        parse_randomization(randomize)
    except ValueError as exc:
        raise EvalError(f"--randomize: {exc}") from None
    return EnvConfig.get_choice_class(spec.name)(randomize=randomize)


def make_vector_env(env_name: str, n_envs: int, use_async: bool = False, randomize: str = "off") -> Any:
    """n_envs copies of the env lerobot-eval makes for the task (the gym id and kwargs of its EnvConfig's
    `sim_settings()`), with Dict observations {"agent_pos": (18,)} and no frame rendered, in a Gymnasium
    vector env with same-step autoreset (async: one forkserver process per env)."""
    if n_envs < 1:
        raise EvalError(f"--n-envs {n_envs}, expected >= 1")
    gym_settings = make_env_config(env_name, randomize).sim_settings()["kwargs"]
    kwargs = {**gym_settings["gym_kwargs"], "obs_type": "lerobot"}  # the same episodes, without the frames
    make = partial(
        make_registered_env, gym_settings["gym_id"], disable_env_checker=gym_settings["disable_env_checker"],
        **kwargs,
    )  # fmt: skip
    autoreset = gym.vector.AutoresetMode.SAME_STEP
    if use_async and n_envs > 1:
        return gym.vector.AsyncVectorEnv([make] * n_envs, autoreset_mode=autoreset, context="forkserver")
    return gym.vector.SyncVectorEnv([make] * n_envs, autoreset_mode=autoreset)


def _states(obs: Any) -> np.ndarray:
    """(B, 18) observation.state from a vector env's observation (Dict {"agent_pos"} or Box)."""
    return np.asarray(obs["agent_pos"] if isinstance(obs, dict) else obs, dtype=np.float32)


def run_episodes(
    policy: BatchPolicy,
    vec: Any,
    seeds: Sequence[int],
    progress: bool = True,
    hidden_state: Sequence[float] | None = None,
) -> list[EpisodeResult]:
    """Run one episode per seed in waves of vec.num_envs (see the module docstring); `hidden_state`: every
    episode at that pose (x m, y m, yaw rad) instead of a drawn one (repeatability tests)."""
    B = int(vec.num_envs)
    control_dt = float(vec.call("control_dt")[0])
    max_steps = int(vec.call("max_episode_steps")[0])
    metrics = task_of_vector_env(vec).metrics
    n = len(seeds)
    n_waves = -(-n // B)
    padded = [*seeds, *range(seeds[-1] + 1, seeds[-1] + 1 + n_waves * B - n)]  # a full last wave
    bar = None
    if progress:
        bar = tqdm(total=n, desc="eval", unit="ep")
    results: list[EpisodeResult] = []
    try:
        for w in range(n_waves):
            wave = padded[w * B : (w + 1) * B]
            t0 = time.perf_counter()
            options = None if hidden_state is None else {"hidden_state": list(hidden_state)}
            obs, info = vec.reset(seed=list(wave), options=options)
            obs = _states(obs)
            infos = _split_info(info, B)
            hidden = [np.asarray(inf["hidden_state"], dtype=np.float64).tolist() for inf in infos]
            policy.reset(wave, obs, infos)
            done = np.zeros(B, dtype=bool)
            steps = np.zeros(B, dtype=int)
            success_step: list[int | None] = [None] * B
            forces: list[list[float]] = [[] for _ in range(B)]
            series: list[dict[str, list[float]]] = [{m.key: [] for m in metrics} for _ in range(B)]
            unstable = np.zeros(B, dtype=bool)
            wall = np.zeros(B)
            for _ in range(max_steps):
                if done.all():
                    break
                actions = np.asarray(policy.act(obs, infos), dtype=np.float32)  # (B, 6)
                if actions.shape != (B, schema.ACTION_DIM):
                    raise EvalError(
                        f"policy returned actions of shape {actions.shape}, "
                        f"expected ({B}, {schema.ACTION_DIM})"
                    )
                obs, _, terminated, truncated, info = vec.step(actions)
                obs = _states(obs)
                infos = _split_info(info, B)
                now = time.perf_counter() - t0
                for i in np.flatnonzero(~done).tolist():
                    steps[i] += 1
                    forces[i].append(float(infos[i]["contact_force"]))
                    for m in metrics:
                        series[i][m.key].append(float(infos[i][m.key]))
                    unstable[i] = bool(infos[i]["sim_unstable"])
                    if success_step[i] is None and bool(infos[i]["is_success"]):
                        success_step[i] = int(steps[i])
                    if terminated[i] or truncated[i]:
                        done[i] = True
                        wall[i] = now
            wall[~done] = time.perf_counter() - t0
            for i in range(B):
                j = w * B + i
                if j >= n:
                    continue
                results.append(
                    EpisodeResult(
                        episode_index=j,
                        seed=int(wave[i]),
                        hidden_state=hidden[i],
                        success=success_step[i] is not None,
                        steps=int(steps[i]),
                        success_step=success_step[i],
                        sim_time_s=round(float(steps[i]) * control_dt, 6),
                        wall_time_s=float(wall[i]),
                        mean_contact_force=mean_or_nan(forces[i]),
                        peak_contact_force=max(forces[i]) if forces[i] else float("nan"),
                        sim_unstable=bool(unstable[i]),
                        metrics={m.name: m.of(series[i][m.key]) for m in metrics},
                    )
                )
            if bar is not None:
                bar.update(min(B, n - w * B))
                rate = sum(r.success for r in results) / len(results)
                bar.set_postfix(success=f"{100 * rate:.1f}%")
    finally:
        if bar is not None:
            bar.close()
    return results


def task_of_vector_env(vec: Any) -> TaskSpec:
    """The registry entry of a vector env's task (from its first sub-env's class)."""
    return get_task(str(vec.call("task_name")[0]))


def summarize(results: Sequence[EpisodeResult], wall_s: float) -> dict[str, Any]:
    """Summary figures over the episodes (forces in N, times in s)."""
    if not results:
        raise EvalError("no episodes were run, expected --episodes >= 1")
    n = len(results)
    k = sum(r.success for r in results)
    sr = SuccessRate.of(k, n)
    ok = [r for r in results if r.success]
    return {
        "n_episodes": n,
        "successes": k,
        "success_rate": sr.rate,
        "pc_success": 100.0 * sr.rate,  # lerobot-eval's name
        "ci95_low": sr.low,
        "ci95_high": sr.high,
        "ci_method": "wilson",
        "summary": f"success {sr}",
        "mean_contact_force": mean_or_nan([r.mean_contact_force for r in results]),
        "mean_peak_contact_force": mean_or_nan([r.peak_contact_force for r in results]),
        "max_peak_contact_force": max(r.peak_contact_force for r in results),
        "mean_episode_sim_time_s": mean_or_nan([r.sim_time_s for r in results]),
        "mean_success_sim_time_s": mean_or_nan([r.sim_time_s for r in ok]),
        "mean_steps": mean_or_nan([float(r.steps) for r in results]),
        "sim_unstable_episodes": sum(r.sim_unstable for r in results),
        "metrics": {k: mean_or_nan([r.metrics[k] for r in results]) for k in results[0].metrics},
        "wall_time_s": wall_s,
        "wall_time_per_episode_s": wall_s / n,
    }

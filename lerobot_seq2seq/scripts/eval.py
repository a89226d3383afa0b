"""seq2seq-eval: success rate of a policy (or of the expert pair) over seeded held-out episodes.

    seq2seq-eval --policy.path outputs/train/seq2seq/checkpoints/last/pretrained_model --env door_open \
        --episodes 200 --seed 0 --n-envs 4 --output-dir outputs/eval/seq2seq
    seq2seq-eval --expert --env door_open --episodes 200 --seed 0 --n-envs 4     # the paper's "Expert" column

(`python -m lerobot_seq2seq.scripts.eval ...` before `pip install -e .`.)

Any task of the registry (`sim_envs.tasks`: `--env door_open`, `--env snap_on`, ...). Its vector envs are
Gymnasium's (sync, or `--async`, same-step autoreset) of the env lerobot-eval makes: the gym id and kwargs of
the task's LeRobot `EnvConfig.sim_settings()`, with state-only observations (no frame is rendered) and the
env's whole `info` (LeRobot 0.7's own vector env passes on success only); episodes run in waves of `--n-envs`
envs: every env of a wave is reset with its own seed, the wave steps until all its envs are done, envs that
finished are masked out (their later steps are ignored, as in lerobot-eval's rollout; an env's last step is
read from `final_info`), then the next wave starts with `policy.reset()`. Episode j (0-based) has seed
`EVAL_SEED_BASE + seed + j`; a wave is always full, as in lerobot-eval, and the extra episodes of the last
wave are dropped. `lerobot-eval --seed=<EVAL_SEED_BASE + seed> --eval.batch_size=<n-envs>` therefore runs the
very same episodes, and the per-episode seeds are in both reports.

Held-out seeds: `record --seed s` uses seeds s, s+1, ... (far below `schema.EVAL_SEED_BASE` = 1,000,000)
and evaluation uses EVAL_SEED_BASE + seed + j with seed >= 0, so the two ranges cannot meet. On top of the
convention, the training dataset's recorded seeds (`meta/seq2seq_episodes.jsonl` and the attempt range in
`meta/seq2seq_info.json`; the dataset is found from the checkpoint's `train_config.json`, or
`--dataset-root`) are checked, and an overlap is refused (`--no-seed-check` skips this check, e.g. when the
dataset is not on this machine).

Outputs in `--output-dir`: `eval_info.json` (summary + one row per episode) and `eval_table.md`.
Per episode: seed, hidden state, success, steps, episode time (sim s and wall s), mean and peak contact
force (N, |f_ext| after every step), sim_unstable, and the task's own metrics, read from the env's `info` as
its `TaskSpec.metrics` say (door-open: final hinge angle; snap-on: latched, position and yaw error, peak latch
deflection). A LeRobot checkpoint folder's model card (`README.md`, lerobot_seq2seq/model_card.py) also gets
the result, in its Evaluation section: one row per setting (task, episodes, seed, randomization, wrench
ablation, fixed pose), replaced when the same setting is evaluated again (`--no-card`: leave the card
alone). A card that cannot be written is a warning, never a failed evaluation.

Touch ablation: `--zero-wrench` feeds the policy observations whose wrench channels (observation.state[0:6],
physical units: the sensor reads zero) are zero (`ZeroWrench`); the env is unchanged. Realistic sensor
noise instead: `--randomize noise`.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from datetime import datetime
from functools import partial
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.harness.tasks import TaskError, recorded_task, task_spec
from lerobot_seq2seq.scripts.help_format import DefaultsHelpFormatter
from lerobot_seq2seq.scripts.stats import SuccessRate, json_safe, mean_or_nan

EXPERT = "expert"  # --policy.path expert: the task's scripted exploration + oracle skill pair
EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
logger = logging.getLogger(__name__)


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


def training_dataset_root(policy_path: str | Path) -> Path | None:
    """The dataset a checkpoint was trained on, from its `train_config.json` (lerobot-train writes it beside
    config.json): `dataset.root`, else `$HF_LEROBOT_HOME/<dataset.repo_id>`. None when unknown."""
    path = Path(policy_path) / "train_config.json"
    if not path.is_file():
        return None
    ds = json.loads(path.read_text()).get("dataset") or {}
    if ds.get("root"):
        return Path(ds["root"])
    if ds.get("repo_id"):
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(HF_LEROBOT_HOME) / str(ds["repo_id"])
    return None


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


class LeRobotPolicy:
    """A LeRobot checkpoint loaded as lerobot-eval loads it (make_policy with the env config, processors
    from the checkpoint), fed the same batch: {observation.state (B, 18) float32, task}."""

    def __init__(
        self,
        path: str | Path,
        env_name: str,
        device: str = "cpu",
        overrides: dict[str, Any] | None = None,
    ) -> None:
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import make_policy, make_pre_post_processors

        import lerobot_policy_seq2seq  # noqa: F401  registers the policy types and the env configs

        path = Path(path)
        if not (path / "config.json").is_file():
            raise EvalError(
                f"--policy.path {path} has no config.json, expected a LeRobot checkpoint folder "
                "(.../checkpoints/<step>/pretrained_model) or 'expert'"
            )
        cfg = PreTrainedConfig.from_pretrained(str(path))
        self.overrides: dict[str, Any] = dict(overrides or {})  # the run-time settings it was built with
        if overrides:
            cfg = override_config(cfg, overrides)
        cfg.pretrained_path = path
        cfg.device = device
        env_cfg = make_env_config(env_name)
        self.policy = make_policy(cfg=cfg, env_cfg=env_cfg)
        self.policy.eval()
        self.pre, self.post = make_pre_post_processors(
            policy_cfg=cfg,
            pretrained_path=str(path),
            preprocessor_overrides={"device_processor": {"device": device}},
        )
        self.task = task_spec(env_name).task  # the task string of the recordings
        self.name = f"{cfg.type}:{path}"

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        # As lerobot-eval's rollout: the processors too (a step may latch per-episode state).
        self.policy.reset()
        self.pre.reset()
        self.post.reset()

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        import torch
        from lerobot.processor import policy_output_to_transition, transition_to_policy_action

        batch = {
            schema.OBS_STATE: torch.from_numpy(np.asarray(obs, dtype=np.float32)),  # (B, 18)
            "task": [self.task] * obs.shape[0],
        }
        batch = self.pre(batch)
        with torch.inference_mode():
            # A bare action or a PolicyOutput (LeRobot 0.7): the action (B, 6) either way.
            output = self.policy.select_action(batch)
            action = transition_to_policy_action(policy_output_to_transition(output))
        action = self.post(action)
        return np.asarray(action.to("cpu").numpy(), dtype=np.float32)  # (B, 6)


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
    from lerobot.envs.configs import EnvConfig

    import lerobot_policy_seq2seq  # noqa: F401  registers the env configs
    from sim_envs.randomization import parse

    spec = task_spec(env_name)
    try:
        parse(randomize)
    except ValueError as exc:
        raise EvalError(f"--randomize: {exc}") from None
    return EnvConfig.get_choice_class(spec.name)(randomize=randomize)


def make_vector_env(env_name: str, n_envs: int, use_async: bool = False, randomize: str = "off") -> Any:
    """n_envs copies of the env lerobot-eval makes for the task (the gym id and kwargs of its EnvConfig's
    `sim_settings()`), with Dict observations {"agent_pos": (18,)} and no frame rendered, in a Gymnasium
    vector env with same-step autoreset (async: one forkserver process per env)."""
    import gymnasium as gym

    from sim_envs.tasks import make_registered_env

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
        from tqdm import tqdm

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


def task_of_vector_env(vec: Any) -> Any:
    """The registry entry of a vector env's task (from its first sub-env's class)."""
    from sim_envs.tasks import get_task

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


@dataclass
class EvalConfig:
    policy_path: str  # a checkpoint folder, or "expert"
    env: str = "door_open"
    episodes: int = 200
    seed: int = 0
    n_envs: int = 4
    use_async: bool = False
    output_dir: str | None = None
    device: str = "cpu"
    dataset_root: str | None = None
    seed_check: bool = True  # False: skip the dataset check (the EVAL_SEED_BASE convention still holds)
    progress: bool = True
    randomize: str = "off"  # sensor / dynamics perturbations (sim_envs.randomization)
    hidden_state: list[float] | None = None  # a fixed pose for every episode (None: drawn per seed)
    zero_wrench: bool = False  # touch ablation: the policy sees observation.state[0:6] = 0 (ZeroWrench)
    # run-time settings of a LeRobot checkpoint's policy config (e.g. observation_latency_steps), validated
    policy_overrides: dict[str, Any] = field(default_factory=dict)
    update_card: bool = True  # record the result in a LeRobot checkpoint folder's model card (README.md)


def evaluate(cfg: EvalConfig, policy: BatchPolicy | None = None) -> dict[str, Any]:
    """Run the evaluation of `cfg` (with `policy` instead of cfg.policy_path when given); write the
    outputs when cfg.output_dir is set; return {"config", "seeds", "summary", "episodes"}."""
    if cfg.episodes < 1:
        raise EvalError(f"--episodes {cfg.episodes}, expected >= 1")
    seeds = eval_seeds(cfg.seed, cfg.episodes)
    is_expert = policy is None and cfg.policy_path == EXPERT
    dataset_root = cfg.dataset_root
    if dataset_root is None and policy is None and not is_expert:
        found = training_dataset_root(cfg.policy_path)
        dataset_root = None if found is None else str(found)
    if not cfg.seed_check:
        logger.warning("--no-seed-check: evaluation seeds not checked against the training dataset")
        dataset_root = None
    elif dataset_root is not None:
        check_disjoint(seeds, dataset_root)
        if not is_expert and policy is None:
            check_task(cfg.env, cfg.policy_path, dataset_root)
    elif not is_expert:
        logger.warning(
            "the training dataset of %s is unknown (no train_config.json): the evaluation seeds are held out "
            "only by convention (>= EVAL_SEED_BASE); pass --dataset-root to check them",
            cfg.policy_path,
        )
    vec = make_vector_env(cfg.env, min(cfg.n_envs, cfg.episodes), cfg.use_async, cfg.randomize)
    card_folder: Path | None = None  # the LeRobot checkpoint folder whose model card gets the result
    try:
        if policy is None and not is_expert:  # an RL baseline's checkpoint (lerobot_seq2seq/baselines)
            from lerobot_seq2seq.baselines import policy as rl

            try:
                if rl.is_rl_checkpoint(cfg.policy_path):
                    policy = rl.load_policy(cfg.policy_path, cfg.env)
            except rl.CheckpointError as exc:
                raise EvalError(str(exc)) from None
        if policy is None:
            if cfg.policy_overrides and is_expert:
                raise EvalError("--policy.set applies to a LeRobot checkpoint, not to the expert")
            policy = (
                ExpertPolicy(cfg.env)
                if is_expert
                else LeRobotPolicy(cfg.policy_path, cfg.env, cfg.device, cfg.policy_overrides)
            )
        elif cfg.policy_overrides and not isinstance(policy, LeRobotPolicy):
            raise EvalError(f"--policy.set applies to a LeRobot checkpoint, not to {type(policy).__name__}")
        elif isinstance(policy, LeRobotPolicy) and policy.overrides != dict(cfg.policy_overrides):
            # the settings are applied when a checkpoint is loaded: a policy built by the caller has its own
            raise EvalError(
                f"policy_overrides {dict(cfg.policy_overrides)} but the LeRobotPolicy passed was built with "
                f"{policy.overrides}: build it with LeRobotPolicy(path, env, device, overrides) to match, or "
                "pass no policy and let evaluate load it"
            )
        card_folder = Path(cfg.policy_path) if isinstance(policy, LeRobotPolicy) and cfg.update_card else None
        if cfg.zero_wrench:
            policy = ZeroWrench(policy)
        from lerobot.utils.random_utils import set_seed

        set_seed(seeds[0])  # as lerobot-eval's set_seed(cfg.seed): same global RNG for sampling policies
        t0 = time.perf_counter()
        results = run_episodes(policy, vec, seeds, progress=cfg.progress, hidden_state=cfg.hidden_state)
        wall = time.perf_counter() - t0
    finally:
        vec.close()
    out: dict[str, Any] = {
        "config": {**asdict(cfg), "policy": getattr(policy, "name", type(policy).__name__)},
        "seeds": {
            "eval_seed_base": schema.EVAL_SEED_BASE,
            "first": seeds[0],
            "last": seeds[-1],
            "checked_against_dataset": dataset_root,
            "lerobot_eval_equivalent": f"--seed={seeds[0]} --eval.batch_size={min(cfg.n_envs, cfg.episodes)}",
        },
        "summary": summarize(results, wall),
        "episodes": [asdict(r) for r in results],
        "created": datetime.now().isoformat(timespec="seconds"),
    }
    if card_folder is not None:
        card = record_in_card(card_folder, out)
        out["model_card"] = None if card is None else str(card)
    if cfg.output_dir is not None:
        write_outputs(Path(cfg.output_dir), out)
    return out


def record_in_card(folder: Path, out: dict[str, Any]) -> Path | None:
    """Add the result `out` to the model card of the checkpoint `folder` (model_card.record_evaluation);
    a card that cannot be written is a warning (the evaluation stands). The card's path, or None."""
    from lerobot_seq2seq import model_card

    try:
        return model_card.record_evaluation(folder, model_card.Evaluation.from_eval_output(out))
    except Exception as exc:  # never fail an evaluation over its card (read-only folder, a foreign card, ...)
        logger.warning("the result was not recorded in the model card of %s: %s", folder, exc)
        return None


def _fmt(v: Any) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.4g}"


def markdown_table(out: dict[str, Any]) -> str:
    s = out["summary"]
    metric_names = list(out["episodes"][0]["metrics"]) if out["episodes"] else []
    lines = [
        f"# Evaluation: {out['config']['policy']} on {out['config']['env']}",
        "",
        f"**{s['summary']}**, seeds {out['seeds']['first']}-{out['seeds']['last']}",
        "",
        "| metric | value |",
        "|---|---|",
        f"| episodes | {s['n_episodes']} |",
        f"| success rate | {s['pc_success']:.1f}% [95% Wilson CI {100 * s['ci95_low']:.1f}, "
        f"{100 * s['ci95_high']:.1f}] |",
        f"| mean contact force (N) | {s['mean_contact_force']:.2f} |",
        f"| mean / max peak contact force (N) | {s['mean_peak_contact_force']:.2f} / "
        f"{s['max_peak_contact_force']:.2f} |",
        f"| mean episode time (sim s), all / successful | {s['mean_episode_sim_time_s']:.2f} / "
        f"{s['mean_success_sim_time_s']:.2f} |",
        f"| sim-unstable episodes | {s['sim_unstable_episodes']} |",
        f"| wall time (s), total / per episode | {s['wall_time_s']:.1f} / "
        f"{s['wall_time_per_episode_s']:.3f} |",
        *[f"| mean {k.replace('_', ' ')} | {_fmt(v)} |" for k, v in s.get("metrics", {}).items()],
        "",
        "| episode | seed | hidden x (m) | hidden y (m) | hidden yaw (deg) | success | steps | time (s) "
        "| mean force (N) | peak force (N) | "
        + "".join(f"{k.replace('_', ' ')} | " for k in metric_names)
        + "unstable |",
        "|---|---|---|---|---|---|---|---|---|---|" + "---|" * len(metric_names) + "---|",
    ]
    for r in out["episodes"]:
        x, y, yaw = r["hidden_state"]
        values = "".join(f"{_fmt(r['metrics'].get(k))} | " for k in metric_names)
        lines.append(
            f"| {r['episode_index']} | {r['seed']} | {x:.3f} | {y:.3f} | {np.rad2deg(yaw):.1f} "
            f"| {'yes' if r['success'] else 'no'} | {r['steps']} | {r['sim_time_s']:.1f} "
            f"| {r['mean_contact_force']:.2f} | {r['peak_contact_force']:.2f} | {values}"
            f"{'yes' if r['sim_unstable'] else ''} |"
        )
    return "\n".join(lines) + "\n"


def write_outputs(output_dir: Path, out: dict[str, Any]) -> None:
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "eval_info.json").write_text(json.dumps(json_safe(out), indent=2))
    (output_dir / "eval_table.md").write_text(markdown_table(out))


# ── command line ────────────────────────────────────────────────────────────────────────────────────────


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="seq2seq-eval",
        formatter_class=DefaultsHelpFormatter,
        description="Success rate (95% Wilson interval), contact forces and episode times of a policy over "
        "seeded held-out episodes on gymnasium vector envs.",
    )
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument(
        "--policy.path", "--policy-path", dest="policy_path", help="checkpoint folder, or 'expert'"
    )
    who.add_argument("--expert", action="store_true", help="evaluate the scripted expert pair")
    p.add_argument("--env", default="door_open", help="task of the registry (sim_envs/tasks)")
    p.add_argument("--episodes", type=int, default=200, help="held-out episodes")
    p.add_argument("--seed", type=int, default=0, help="episode j uses seed EVAL_SEED_BASE + seed + j")
    p.add_argument("--n-envs", type=int, default=4, help="envs stepping together (the wave size)")
    p.add_argument("--async", dest="use_async", action="store_true", help="AsyncVectorEnv (one process/env)")
    p.add_argument("--output-dir", default=None, help="default: outputs/eval/<date>_<time>_<policy>")
    p.add_argument("--device", default="cpu", help="torch device of the policy")
    p.add_argument("--dataset-root", default=None, help="training dataset to check the seeds against")
    p.add_argument(
        "--no-seed-check",
        action="store_true",
        help="do not check the seeds and the task against the training dataset (e.g. on another machine)",
    )
    p.add_argument(
        "--randomize",
        default="off",
        help="sensor and dynamics perturbations: off, realistic, or factors among noise, bias, drift, "
        "filter, latency, friction, joints, gains, start (e.g. bias,latency); see sim_envs/randomization.py",
    )
    p.add_argument(
        "--hidden-state", nargs=3, type=float, default=None, metavar=("X", "Y", "YAW"),
        help="run every episode at this object pose (m, m, rad) instead of a drawn one (repeatability)",
    )  # fmt: skip
    p.add_argument(
        "--zero-wrench",
        action="store_true",
        help="touch ablation: the policy gets observation.state with the wrench (0:6) zeroed; the env is "
        "unchanged (for realistic sensor noise use --randomize noise)",
    )
    p.add_argument(
        "--no-card",
        action="store_true",
        help="do not record the result in the checkpoint's model card (README.md)",
    )
    p.add_argument(
        "--policy.set",
        dest="policy_set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a run-time setting of the checkpoint's policy config, e.g. observation_latency_steps=1 (the "
        "robot's known observation latency); repeatable",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    args = build_parser().parse_args(argv)
    policy_path = EXPERT if args.expert else str(args.policy_path)
    name = EXPERT if policy_path == EXPERT else Path(policy_path).name
    output_dir = args.output_dir or str(
        Path("outputs/eval") / f"{datetime.now():%Y-%m-%d_%H-%M-%S}_{name}_{args.env}"
    )
    cfg = EvalConfig(
        policy_path=policy_path,
        env=args.env,
        episodes=args.episodes,
        seed=args.seed,
        n_envs=args.n_envs,
        use_async=args.use_async,
        output_dir=output_dir,
        device=args.device,
        dataset_root=args.dataset_root,
        seed_check=not args.no_seed_check,
        progress=not args.no_progress,
        randomize=args.randomize,
        hidden_state=args.hidden_state,
        zero_wrench=args.zero_wrench,
        update_card=not args.no_card,
    )
    try:
        cfg.policy_overrides = parse_overrides(args.policy_set)
        out = evaluate(cfg)
    except (EvalError, TaskError) as exc:
        print(f"seq2seq-eval: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("seq2seq-eval: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    s = out["summary"]
    print(
        f"{s['summary']}; contact force mean {s['mean_contact_force']:.2f} N, peak "
        f"{s['mean_peak_contact_force']:.2f} N (max {s['max_peak_contact_force']:.2f} N); episode "
        f"{s['mean_episode_sim_time_s']:.2f} s sim; wall {s['wall_time_s']:.1f} s"
    )
    print(f"wrote {Path(output_dir) / 'eval_info.json'} and {Path(output_dir) / 'eval_table.md'}")
    if out.get("model_card"):
        print(f"recorded in the model card {out['model_card']}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

"""One evaluation: a policy (a checkpoint folder, the expert, or a `BatchPolicy` given) over seeded held-out
episodes of a task (`EvalConfig` -> `evaluate`), its checks against the training dataset (seeds and task),
its outputs (`eval_info.json`, `eval_table.md`: `write_outputs`, `markdown_table`) and its row in a LeRobot
checkpoint's model card (`record_in_card`). seq2seq-eval (lerobot_seq2seq/scripts/eval.py) is its command
line; its docstring describes the episodes, the seeds and the outputs."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.harness.checkpoints import (
    CheckpointError,
    LeRobotPolicy,
    load_policy,
    training_dataset_root,
)
from lerobot_seq2seq.harness.rollout import (
    EXPERT,
    BatchPolicy,
    EvalError,
    ZeroWrench,
    check_disjoint,
    check_task,
    eval_seeds,
    make_vector_env,
    run_episodes,
    summarize,
)
from lerobot_seq2seq.scripts.stats import json_safe

logger = logging.getLogger(__name__)


@dataclass
class EvalConfig:
    """One evaluation, as seq2seq-eval's options set it (the same names, without the dashes)."""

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
        if policy is None:  # a LeRobot or an RL baseline's checkpoint, or the expert
            try:
                policy = load_policy(cfg.policy_path, cfg.env, cfg.device, cfg.policy_overrides)
            except CheckpointError as exc:
                raise EvalError(str(exc)) from None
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
        from lerobot.utils.random_utils import set_seed  # noqa: PLC0415  LeRobot: seconds, not for --help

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
    from lerobot_seq2seq import model_card  # noqa: PLC0415  imports LeRobot: seconds, not for --help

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

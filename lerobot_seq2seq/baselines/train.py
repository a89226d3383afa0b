"""One training run of an RL baseline: learn, evaluate every `eval_every` steps on held-out seeds through
the evaluation harness (harness/evaluation.py, the same episodes and success as every other row), keep the
last checkpoint, and end with the Table I evaluation (`final_episodes` on other held-out seeds).

Run folder (`RLConfig.output_dir`): run.json (the config), curve.csv (curves.CurvePoint rows), log.jsonl
(one line per evaluation: steps, wall time, updates, last losses, success), checkpoint/ (the last one,
policy.py's format), resume/ (the state to go on from, written after each evaluation: resume.py),
final_eval/ (eval_info.json, eval_table.md).

Seeds: training env i starts from seed `seed * 1000 + i` and then follows its own generator; demonstrations
use seeds demo_seed.. (< 1,000,000); evaluations EVAL_SEED_BASE + eval_seed + j, the final one
EVAL_SEED_BASE + final_eval_seed + j: disjoint from the demonstrations by the recorder's convention.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from dataset_tools.optional import import_optional
from lerobot_seq2seq.baselines.config import RLConfig
from lerobot_seq2seq.baselines.curves import CurvePoint, append_point
from lerobot_seq2seq.baselines.demos import expert_demos
from lerobot_seq2seq.baselines.envs import make_train_env
from lerobot_seq2seq.baselines.policy import RLPolicy, load_agent, save_checkpoint
from lerobot_seq2seq.baselines.recurrent import RecurrentAgent
from lerobot_seq2seq.baselines.resume import RESUME_DIR, check_resumable, load_resume, save_resume
from lerobot_seq2seq.baselines.sac_mdp import SB3SacAgent
from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate

logger = logging.getLogger(__name__)


def build_agent(cfg: RLConfig) -> Any:
    """The method's agent, with its envs (and demonstrations)."""
    if not cfg.spec.recurrent:
        return SB3SacAgent(cfg)
    envs = [make_train_env(cfg.task, False, cfg.start_mode, cfg.reward_type) for _ in range(cfg.n_envs)]
    demos = expert_demos(cfg.task, cfg.demos, cfg.demo_seed, cfg.reward_type) if cfg.spec.uses_demos else None
    return RecurrentAgent(cfg, envs, demos)


def evaluate_checkpoint(
    folder: Path, cfg: RLConfig, episodes: int, seed: int, output_dir: Path | None
) -> Any:
    """The harness's evaluation of the checkpoint in `folder` (loaded back from disk)."""
    ecfg = EvalConfig(
        policy_path=str(folder),
        env=cfg.task,
        episodes=episodes,
        seed=seed,
        n_envs=min(cfg.eval_envs, episodes),
        output_dir=None if output_dir is None else str(output_dir),
        progress=False,
        seed_check=False,  # demonstrations use seeds < EVAL_SEED_BASE (demos.py); no dataset to check
    )
    return evaluate(ecfg, policy=RLPolicy(load_agent(folder), cfg.task))


def train(cfg: RLConfig, resume: bool = False) -> dict[str, Any]:
    """Run `cfg` to its end; returns the final summary (also in the run folder). `resume`: go on from the
    resume state the run folder holds (the last evaluation's; `cfg` must be the run's own, total_steps may
    grow): curve and log rows past it are dropped and relearned, episodes in flight at the interruption
    are not kept, the envs start new ones from seeds drawn from (seed, steps)."""
    torch.set_num_threads(cfg.threads)
    run = Path(cfg.output_dir)
    if not cfg.spec.recurrent:  # its optional dependency, checked before anything is written
        import_optional("stable_baselines3", f"the {cfg.method} baseline")
    if resume:
        check_resumable(run, cfg)
    elif (run / "curve.csv").exists() or (run / RESUME_DIR).exists():
        raise FileExistsError(
            f"{run} already holds a run (curve.csv): resume it (seq2seq-rl resume --output-dir {run}), "
            "choose another --output-dir or remove it"
        )
    run.mkdir(parents=True, exist_ok=True)
    (run / "run.json").write_text(json.dumps(asdict(cfg), indent=2))
    ckpt = run / "checkpoint"
    t0 = time.perf_counter()
    agent = build_agent(cfg)
    done = {"wall_s": 0.0, "eval_wall_s": 0.0}  # what the run spent before a resume
    if resume:
        done = load_resume(run, agent, cfg)
        logger.info("%s: resumed at %d interaction steps", cfg.method, agent.steps)
    build_s = time.perf_counter() - t0
    t_train = time.perf_counter()
    eval_s = 0.0

    def train_wall() -> float:
        return done["wall_s"] + time.perf_counter() - t_train - eval_s

    while agent.steps < cfg.total_steps:
        chunk = min(cfg.eval_every - agent.steps % cfg.eval_every, cfg.total_steps - agent.steps)
        prefix = cfg.skill_prefix_at(agent.steps)  # the start-state curriculum's K for this chunk
        for env in agent.train_envs:
            env.skill_prefix_max, env.prefix_steps = prefix, 0
        agent.learn(chunk)
        wall = train_wall()
        extra: dict[str, Any] = {"wall_s": wall, "updates": _updates(agent)}
        if cfg.curriculum_steps:  # K and the skill-expert steps its starts played (not interaction steps)
            extra["skill_prefix_max"] = prefix
            extra["expert_prefix_steps"] = sum(int(env.prefix_steps) for env in agent.train_envs)
        save_checkpoint(ckpt, cfg, agent, agent.steps, extra)
        te = time.perf_counter()
        out = evaluate_checkpoint(ckpt, cfg, cfg.eval_episodes, cfg.eval_seed, None)
        eval_s += time.perf_counter() - te
        s = out["summary"]
        append_point(
            run / "curve.csv",
            CurvePoint(agent.steps, s["success_rate"], s["ci95_low"], s["ci95_high"], s["n_episodes"], wall),
        )
        line = {"interaction_steps": agent.steps, **extra, "success": s["summary"], "losses": _losses(agent)}
        with (run / "log.jsonl").open("a") as f:
            f.write(json.dumps(line) + "\n")
        save_resume(run, agent, {"wall_s": wall, "eval_wall_s": done["eval_wall_s"] + eval_s})
        logger.info("%s %d steps (%.0f s): %s", cfg.method, agent.steps, wall, s["summary"])
    train_s = train_wall()
    out = evaluate_checkpoint(ckpt, cfg, cfg.final_episodes, cfg.final_eval_seed, run / "final_eval")
    summary = {
        "method": cfg.method,
        "label": cfg.spec.label,
        "task": cfg.task,
        "interaction_steps": agent.steps,
        "updates": _updates(agent),
        "train_wall_s": train_s,
        "eval_wall_s": done["eval_wall_s"] + eval_s,
        "setup_wall_s": build_s,
        "resumed": resume,
        "final": out["summary"]["summary"],
        "final_success_rate": out["summary"]["success_rate"],
        "final_ci95": [out["summary"]["ci95_low"], out["summary"]["ci95_high"]],
    }
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def resume_config(run: str | Path, total_steps: int | None = None) -> RLConfig:
    """The RLConfig a run folder was started with (run.json), with `total_steps` raised if given."""
    path = Path(run) / "run.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: expected the folder of a seq2seq-rl train run")
    values = json.loads(path.read_text())
    if total_steps is not None:
        values["total_steps"] = total_steps
    return RLConfig(**values)


def _updates(agent: Any) -> int:
    if hasattr(agent, "updates"):
        return int(agent.updates)
    return int(getattr(agent.model, "_n_updates", 0))


def _losses(agent: Any) -> dict[str, float]:
    return dict(getattr(agent, "last_losses", {}))

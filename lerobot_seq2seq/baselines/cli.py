"""seq2seq-rl: train, evaluate and record with the paper's RL baselines (docs/rl_baselines.md).

    seq2seq-rl train --method sac_mdp --env door_open --total-steps 100000 \
        --output-dir outputs/rl/door_sac_mdp
    seq2seq-rl resume --output-dir outputs/rl/door_sac_mdp --total-steps 500000   # after a stop, or longer
    seq2seq-rl evaluate --policy.path outputs/rl/door_sac_mdp/checkpoint --episodes 200 --seed 10000
    seq2seq-rl record --policy.path outputs/rl/door_sac_mdp/checkpoint --episodes 50 --root data/door_open_sac
    seq2seq-rl plot --curve SAC-MDP=outputs/rl/door_sac_mdp/curve.csv --png docs/rl_curves/door_open.png

`train` takes every field of `RLConfig` (config.py) as --<field-with-dashes>. The checkpoint folder also
evaluates through `seq2seq-eval --policy.path <folder> --env <task>`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dataset_tools.optional import MissingExtraError
from dataset_tools.record import record
from lerobot_seq2seq.baselines.config import METHODS, RLConfig
from lerobot_seq2seq.baselines.curves import plot_curves
from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate
from lerobot_seq2seq.scripts.help_format import DefaultsHelpFormatter
from sim_envs.experts.episode import run_expert_episode

EXIT_OK, EXIT_INVALID = 0, 1
_SKIP = {"extra", "method"}


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", required=True, choices=list(METHODS), help="the baseline")
    for f in dataclasses.fields(RLConfig):
        if f.name in _SKIP:
            continue
        default = f.default
        kind: Any = type(default) if default is not None else str
        if kind is bool:
            kind = _bool
        # the task is --env in every other command; --task stays accepted
        names = ["--env", "--task"] if f.name == "task" else [f"--{f.name.replace('_', '-')}"]
        p.add_argument(*names, dest=f.name, type=kind, default=default, help=f"RLConfig.{f.name}")


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes"):
        return True
    if text.lower() in ("0", "false", "no"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r}, expected true or false")


def _config(args: argparse.Namespace) -> RLConfig:
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(RLConfig) if f.name not in {"extra"}}
    return RLConfig(**values)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="seq2seq-rl", description="The paper's RL baselines (SAC-MDP, RMF-RL, RMF-RL-IL, SQIL)."
    )
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser(
        "train",
        help="train one baseline; curve, checkpoint and final evaluation in --output-dir",
        formatter_class=DefaultsHelpFormatter,
    )
    _add_config_args(t)
    c = sub.add_parser(
        "resume", help="go on with an interrupted (or finished) train run from its last evaluation"
    )
    c.add_argument("--output-dir", required=True, help="the run folder (its run.json gives the config)")
    c.add_argument("--total-steps", type=int, default=None, help="raise the run's total_steps to extend it")
    e = sub.add_parser(
        "evaluate", help="seq2seq-eval of an RL checkpoint", formatter_class=DefaultsHelpFormatter
    )
    e.add_argument(
        "--policy.path",
        "--checkpoint",
        dest="checkpoint",
        required=True,
        help="an RL run's checkpoint folder",
    )
    e.add_argument("--episodes", type=int, default=200, help="held-out episodes")
    e.add_argument("--seed", type=int, default=0, help="episode j uses seed EVAL_SEED_BASE + seed + j")
    e.add_argument("--n-envs", type=int, default=10, help="envs stepping together")
    e.add_argument("--output-dir", default=None, help="where eval_info.json goes (default: not written)")
    r = sub.add_parser(
        "record",
        help="record demonstrations with an RL agent as the skill expert",
        formatter_class=DefaultsHelpFormatter,
    )
    r.add_argument(
        "--policy.path",
        "--checkpoint",
        dest="checkpoint",
        required=True,
        help="an RL run's checkpoint folder",
    )
    r.add_argument("--episodes", type=int, default=50)
    r.add_argument("--root", required=True)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--overwrite", action="store_true")
    r.add_argument("--keep-failed", action="store_true", help="keep the agent's failed episodes too")
    g = sub.add_parser("plot", help="success against interaction steps, from curve CSVs")
    g.add_argument(
        "--curve", action="append", required=True, metavar="LABEL=CSV",
        help="one curve; repeat a label once per training seed to draw their mean with the seeds' range",
    )  # fmt: skip
    g.add_argument("--png", required=True)
    g.add_argument("--title", default="")
    g.add_argument("--logx", action="store_true", help="log-scale steps (imitation and RL curves together)")
    return p


def record_with_agent(
    checkpoint: str | Path,
    episodes: int,
    root: str | Path,
    seed: int = 0,
    overwrite: bool = False,
    keep_failed: bool = False,
) -> Path:
    """Record `episodes` episodes with dataset_tools.record: the task's exploration expert, then the agent as
    the skill expert (failed episodes skipped unless `keep_failed`)."""
    # torch (seconds): after parsing, so that --help stays fast
    from lerobot_seq2seq.baselines.policy import RLSkillExpert, load_agent

    agent = load_agent(checkpoint)
    if not agent.oracle or agent.cfg.start_mode != "explored":
        raise ValueError(
            f"{checkpoint} holds {agent.cfg.spec.label} (start {agent.cfg.start_mode!r}): the skill expert "
            "must be an agent trained after the scripted exploration (sac_mdp, start 'explored')"
        )

    def expert(env: Any, s: int) -> Any:
        return run_expert_episode(env, s, skill=RLSkillExpert(agent))

    return record(
        agent.cfg.task, episodes, root, seed=seed, overwrite=overwrite, keep_failed=keep_failed, expert=expert
    )


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    args = build_parser().parse_args(argv)
    try:
        if args.command == "train":
            from lerobot_seq2seq.baselines.train import train  # torch (seconds): not for --help

            print(json.dumps(train(_config(args)), indent=2))
        elif args.command == "resume":
            from lerobot_seq2seq.baselines.train import resume_config, train  # torch: not for --help

            cfg = resume_config(args.output_dir, args.total_steps)
            print(json.dumps(train(cfg, resume=True), indent=2))
        elif args.command == "evaluate":
            from lerobot_seq2seq.baselines.policy import load_agent  # torch (seconds): not for --help

            task = load_agent(args.checkpoint).cfg.task
            out = evaluate(
                EvalConfig(
                    policy_path=args.checkpoint,
                    env=task,
                    episodes=args.episodes,
                    seed=args.seed,
                    n_envs=args.n_envs,
                    output_dir=args.output_dir,
                    seed_check=False,
                )
            )
            print(out["summary"]["summary"])
        elif args.command == "record":
            root = record_with_agent(
                args.checkpoint, args.episodes, args.root, args.seed, args.overwrite, args.keep_failed
            )
            print(f"wrote {root}")
        else:
            pairs = []
            for item in args.curve:
                label, sep, path = item.partition("=")
                if not sep:
                    raise ValueError(f"--curve {item!r}, expected LABEL=path/to/curve.csv")
                pairs.append((label, path))
            print(f"wrote {plot_curves(pairs, args.png, args.title, args.logx)}")
    except (ValueError, FileExistsError, FileNotFoundError, RuntimeError, MissingExtraError) as exc:
        print(f"seq2seq-rl: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

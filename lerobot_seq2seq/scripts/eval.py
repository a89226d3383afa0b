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

The library is lerobot_seq2seq.harness (rollout: the envs and the loop; checkpoints: policy loading;
evaluation: `evaluate`); this module parses the arguments and prints.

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
import logging
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate
from lerobot_seq2seq.harness.rollout import EXPERT, EvalError, parse_overrides
from lerobot_seq2seq.harness.tasks import TaskError
from lerobot_seq2seq.scripts.help_format import DefaultsHelpFormatter

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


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

"""seq2seq-dagger: the paper's data collection (Fig. 2): the policy explores and plans, the expert corrects
the skills that fail, every pair goes into the LeRobot dataset, and the policy is fine-tuned on it.

    seq2seq-dagger --env door_open --root data/door_open_dagger --output-dir outputs/dagger/door_open \
        --initial-explorations 5 --max-demos 50 --stop-after 10 --seed 0 \
        --initial-steps 1500 --finetune-steps 300 [--resume] [--policy.dim_model=64 ...]

(`python -m lerobot_seq2seq.scripts.dagger ...` before `pip install -e .`.) Any task of the registry.
Unknown `--key=value` arguments (e.g. `--policy.dim_model=64`, `--num_workers=0`) go to every lerobot-train
run. This is the command line; the loop, its stop rules, files and resuming are
`lerobot_seq2seq.harness.dagger`'s (its docstring and docs/dagger.md describe them).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from lerobot_seq2seq.harness.dagger import EXPERTS, LOG_FILE, DaggerConfig, DaggerError, run_dagger
from lerobot_seq2seq.harness.tasks import TaskError

EXIT_OK, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 130


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="seq2seq-dagger",
        allow_abbrev=False,  # unknown --key=value go to lerobot-train: no prefix matching
        description="DAgger collection (the paper's Fig. 2): the policy explores and plans, the expert "
        "corrects failed skills, every pair goes into the dataset, the policy is fine-tuned with "
        "lerobot-train. Unknown --key=value arguments go to lerobot-train.",
    )
    p.add_argument("--env", default="door_open", help="task of the registry (door_open, snap_on)")
    p.add_argument("--root", type=Path, required=True, help="the dataset DAgger grows")
    p.add_argument("--output-dir", type=Path, required=True, help="state, log and checkpoints")
    p.add_argument("--initial-explorations", type=int, default=5, help="expert demos to start from")
    p.add_argument("--max-demos", type=int, default=50)
    p.add_argument("--stop-after", type=int, default=10, help="stop after this many consecutive successes")
    p.add_argument("--seed", type=int, default=0, help="first pose seed (seed, seed+1, ... as record)")
    p.add_argument("--initial-steps", type=int, default=1500, help="lerobot-train steps of the first policy")
    p.add_argument("--finetune-steps", type=int, default=300, help="lerobot-train steps per fine-tune")
    p.add_argument(
        "--final-steps",
        type=int,
        default=None,
        help="after the stop, train from scratch on all the demos for this many steps: the result "
        "(default: --initial-steps; 0: keep the last fine-tuned checkpoint)",
    )
    p.add_argument("--batch-size", type=int, default=None, help="override the config's batch size")
    p.add_argument("--config", type=Path, default=None, help="training config (configs/<env>_seq2seq.json)")
    p.add_argument("--rolling-window", type=int, default=10, help="iterations in the rolling success rate")
    p.add_argument("--expert", default="oracle", choices=EXPERTS, help="who demonstrates and corrects")
    p.add_argument(
        "--resume", action="store_true", help="continue an interrupted run from --root/--output-dir"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="start over: remove --root and the run's files in --output-dir",
    )
    p.add_argument("--no-validate", action="store_true", help="do not validate the dataset every iteration")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args, train_args = build_parser().parse_known_args(argv)
    try:
        cfg = DaggerConfig(
            env=args.env,
            root=args.root,
            output_dir=args.output_dir,
            initial_explorations=args.initial_explorations,
            max_demos=args.max_demos,
            stop_after=args.stop_after,
            seed=args.seed,
            initial_steps=args.initial_steps,
            finetune_steps=args.finetune_steps,
            final_steps=args.final_steps,
            batch_size=args.batch_size,
            config=args.config,
            train_args=tuple(train_args),
            rolling_window=args.rolling_window,
            validate=not args.no_validate,
            resume=args.resume,
            overwrite=args.overwrite,
            progress=not args.no_progress,
            expert=args.expert,
        )
        state = run_dagger(cfg)
    except (DaggerError, TaskError, FileNotFoundError) as exc:
        print(f"seq2seq-dagger: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("seq2seq-dagger: interrupted; continue with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"{state.stop_reason}; dataset {cfg.root}, log {cfg.output_dir / LOG_FILE}")
    print(f"checkpoint {state.checkpoint}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

"""Replay one episode in the rerun viewer: what the robot felt, did and thought.

Sources (docs/replay.md has the full list of what is logged and where):
- a recorded episode of a LeRobot dataset (`--root`, `--episode`); with `--policy.path` too, the policy's
  online belief and plan are computed on the recorded exploration;
- a live rollout of a trained policy in a sim env (`--policy.path`, `--env`, `--seed`, `--render`).

    seq2seq-replay --root data/door_open --episode 3 --save ep3.rrd
    seq2seq-replay --root data/door_open --episode 3 --policy.path outputs/train/x/pretrained_model
    seq2seq-replay --policy.path .../pretrained_model --env door_open --seed 7 --render --spawn

Without a display (and no --save / --serve) the recording is written to outputs/replay/ instead of spawning
a viewer. This is the command line; the traces and their logging are `lerobot_seq2seq.viz`'s (`trace`:
the episode, the belief, the scene; `rerun_log`: the blueprint, the entities, the output).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.harness.checkpoints import load_checkpoint
from lerobot_seq2seq.viz.rerun_log import Output, import_rerun, send
from lerobot_seq2seq.viz.trace import Trace, trace_from_dataset, trace_from_rollout


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="seq2seq-replay",
        description="Replay an episode (recorded or a live policy rollout) in the rerun viewer: wrench "
        "traces, EE path, contacts, the plan against the execution and the online hidden-state estimate.",
    )
    src = p.add_argument_group(
        "source: a recorded episode (--root) or a live rollout (--policy.path + --env)"
    )
    src.add_argument("--root", type=Path, help="LeRobot dataset folder to replay an episode of")
    src.add_argument("--episode", type=int, default=0, help="episode index in --root (default 0)")
    src.add_argument(
        "--policy.path",
        dest="policy_path",
        type=Path,
        help="saved policy (pretrained_model folder): rolled out live, or with --root, its belief and plan "
        "on the recorded exploration",
    )
    src.add_argument(
        "--device", "--policy.device", dest="policy_device", default="cpu", help="torch device (default cpu)"
    )
    src.add_argument(
        "--env", default="door_open", help="task of a live rollout (door_open, snap_on, ...) or its gym id"
    )
    src.add_argument("--seed", type=int, default=0, help="env reset seed of the live rollout (default 0)")
    src.add_argument("--max-steps", type=int, default=None, help="step limit of the live rollout")
    src.add_argument("--render", action="store_true", help="log camera frames of the live rollout")
    out = p.add_argument_group("output (default: spawn a viewer)")
    ex = out.add_mutually_exclusive_group()
    ex.add_argument("--save", metavar="OUT.rrd", help="write the recording to this .rrd file")
    ex.add_argument("--spawn", action="store_true", help="spawn a native rerun viewer")
    ex.add_argument("--serve", action="store_true", help="serve over gRPC and a web viewer, until Ctrl-C")
    out.add_argument("--web-port", type=int, default=None, help="web viewer port for --serve")
    args = p.parse_args(argv)
    if args.root is None and args.policy_path is None:
        p.error(
            "give a source: --root DATASET [--episode N], or --policy.path MODEL [--env door_open --seed S]"
        )
    if args.render and args.root is not None:
        p.error("--render only applies to a live rollout (no --root): recorded episodes have no camera here")
    if not has_display() and not (args.save or args.serve):
        if args.spawn:
            p.error(
                "--spawn needs a display (DISPLAY / WAYLAND_DISPLAY unset): pass --save OUT.rrd or --serve"
            )
        args.save = str(default_save_path(args))
        print(
            f"seq2seq-replay: no display (DISPLAY / WAYLAND_DISPLAY unset): writing the recording to "
            f"{args.save} "
            f"instead of spawning a viewer; open it with `rerun {args.save}` where there is a display",
            file=sys.stderr,
        )
    return args


def has_display() -> bool:
    """Whether a native viewer can open here: always on macOS and Windows, with X11 or Wayland on Linux."""
    return not sys.platform.startswith("linux") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def default_save_path(args: argparse.Namespace) -> Path:
    """Where a recording goes when no viewer can open: outputs/replay/<dataset>_ep<N>.rrd for a recorded
    episode, outputs/replay/<env>_seed<S>.rrd for a live rollout."""
    name = f"{args.root.name}_ep{args.episode}" if args.root is not None else f"{args.env}_seed{args.seed}"
    return Path("outputs") / "replay" / f"{name}.rrd"


def replay(args: argparse.Namespace) -> Trace:
    """Build the trace the arguments describe and send it; returns the trace."""
    import_rerun()  # fail early, before loading a policy or running a sim
    lp = load_checkpoint(args.policy_path, args.policy_device) if args.policy_path is not None else None
    if args.root is not None:
        trace = trace_from_dataset(args.root, args.episode, lp)
    else:
        assert lp is not None
        trace = trace_from_rollout(lp, args.env, args.seed, args.render, args.max_steps)
    send(trace, Output(save=args.save, spawn=args.spawn, serve=args.serve, web_port=args.web_port))
    return trace


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        trace = replay(args)
    except (ImportError, FileNotFoundError, ValueError) as exc:
        print(f"seq2seq-replay: {exc}", file=sys.stderr)
        return 1
    n_e = int(np.count_nonzero(trace.phases == schema.PHASE_EXPLORATION))
    print(f"{trace.source}: {len(trace)} frames ({n_e} exploration), success={trace.episode_success}")
    print(trace.latent_status)
    for note in trace.notes:
        print(f"note: {note}")
    if args.save:
        print(f"saved {args.save}")
    if args.serve:
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())

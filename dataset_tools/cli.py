"""`seq2seq-dataset`: record, convert, validate, info, subset, strip-context, push, pull (`--help` on each).

Exit codes: 0 success, 1 invalid input or dataset (every problem listed), 2 bad command line,
130 interrupted (a recording can be continued with --resume).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dataset_tools import schema
from dataset_tools.errors import DatasetInputError
from dataset_tools.optional import MissingExtraError

if TYPE_CHECKING:
    from dataset_tools.hub import Remote

EXAMPLES = """examples:
  seq2seq-dataset record --env door_open --episodes 50 --seed 0 --root data/door_open
  seq2seq-dataset record --env door_open --episodes 50 --randomize realistic --root data/door_open_rand
  seq2seq-dataset convert --mapping mapping.yaml --input logs/ --root data/real_door
  seq2seq-dataset validate data/door_open
  seq2seq-dataset info data/door_open --plot door_open.png
  seq2seq-dataset subset data/door_open --n 10 --seed 0 --root data/door_open_n10
  seq2seq-dataset strip-context data/old_door --root data/old_door_slim
  seq2seq-dataset push data/door_open --repo-id me/door_open
  seq2seq-dataset pull me/door_open --root data/door_open
"""


def _add_target(p: argparse.ArgumentParser) -> None:
    p.add_argument("--root", type=Path, required=True, help="dataset folder to create (must not exist)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --root")
    p.add_argument("--repo-id", default=None, help="repo id stored with the dataset (default local/<name>)")


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}, expected a whole number >= 1")
    return n


def _share(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = -1.0
    if not 0.0 <= x <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}, expected a share between 0 and 1 (e.g. 0.1)")
    return x


class _Notes(logging.Handler):
    """The dataset tools' notes (e.g. what `convert` dropped or skipped) on stderr, one line each."""

    def emit(self, record: logging.LogRecord) -> None:
        kind = "note" if record.levelno < logging.WARNING else "warning"
        print(f"{kind}: {record.getMessage()}", file=sys.stderr)  # sys.stderr now (tests capture it)


def _show_notes() -> None:
    log = logging.getLogger("dataset_tools")
    if not any(isinstance(h, _Notes) for h in log.handlers):
        log.addHandler(_Notes())
    log.setLevel(logging.INFO)
    log.propagate = False  # once, as above: not again through a root handler an import may have set up


def _randomization(text: str) -> str:
    """A randomization level (sim_envs.randomization), its name; an unknown factor is a bad command line."""
    from dataset_tools.record import RecordError, randomization_level

    try:
        return randomization_level(text)
    except RecordError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--randomize: ")) from None


CONTEXT_REMOVED = (
    f"datasets carry no per-frame episode copy ({schema.CONTEXT}) any more: the policy builds whole "
    "episodes from an episode table it reads once from the frames. Datasets that have the column still "
    "validate and train; `seq2seq-dataset strip-context SRC --root DST` copies one without it"
)


class _RemovedContextFrames(argparse.Action):
    """`--context-frames N` (removed): a bad command line, with the reason."""

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        parser.error(f"--context-frames was removed: {CONTEXT_REMOVED}. Drop the flag.")


class _DeprecatedNoContext(argparse.Action):
    """`--no-context` (deprecated): what it asked for is now the only behaviour."""

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        print(f"note: --no-context is deprecated and will be removed: {CONTEXT_REMOVED}.", file=sys.stderr)


def _add_context_flags(p: argparse.ArgumentParser) -> None:
    """The former episode-context flags, hidden: `--no-context` is accepted (a note), `--context-frames` is
    refused with the reason."""
    p.add_argument("--context-frames", action=_RemovedContextFrames, help=argparse.SUPPRESS)
    p.add_argument("--no-context", nargs=0, action=_DeprecatedNoContext, help=argparse.SUPPRESS)


def _target(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of `_add_target` for the commands that create datasets."""
    return {"overwrite": args.overwrite, "repo_id": args.repo_id}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="seq2seq-dataset",
        description="LeRobot v3 datasets with an exploration/skill split (see docs/dataset-format.md).",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="show LeRobot's log messages")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "record",
        help="roll out the sim experts into a dataset",
        description="Roll out the sim experts into a dataset. Only successful expert episodes "
        "are kept unless --keep-failed (then flagged success=false in meta/seq2seq_episodes.jsonl).",
    )
    p.add_argument("--env", required=True, help="a task of the registry (sim_envs): door_open, snap_on, ...")
    p.add_argument("--episodes", type=int, required=True, help="number of episodes to keep")
    p.add_argument("--seed", type=int, default=0, help="attempt k uses seed SEED+k (default 0)")
    _add_target(p)
    p.add_argument("--resume", action="store_true", help="continue an interrupted recording of --root")
    p.add_argument("--keep-failed", action="store_true", help="keep failed expert episodes, flagged")
    p.add_argument("--videos", action="store_true", help="also store a camera video (off by default)")
    p.add_argument("--max-attempts", type=int, default=None, help="give up after this many rollouts")
    p.add_argument(
        "--randomize",
        type=_randomization,
        default="off",
        metavar="LEVEL",
        help="record under sensor and dynamics perturbations: off (default), realistic, or factors among "
        "noise, bias, drift, filter, latency, friction, joints, gains, start (e.g. bias,latency); see "
        "sim_envs/randomization.py. Stored in meta/seq2seq_info.json; --resume needs the same level",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--checkpoint-every",
        type=_positive_int,
        default=None,
        metavar="N",
        help="make the episodes saved so far loadable every N kept episodes (default 50; a kill loses at "
        "most the episodes since the last checkpoint, --resume redoes them)",
    )
    _add_context_flags(p)

    p = sub.add_parser(
        "convert",
        help="convert CSV/Parquet/NPZ/HDF5 recordings, ROS bags or a LeRobot dataset with a mapping file",
        description="Convert a user's recordings (one CSV or Parquet per episode, one NPZ per "
        "episode, robomimic-style HDF5, ROS 1/ROS 2 bags, a LeRobot v3 dataset) through a YAML/JSON "
        "mapping file; multi-rate streams are resampled onto one control clock (docs/dataset-format.md).",
    )
    p.add_argument("--mapping", type=Path, required=True, help="YAML or JSON mapping file")
    p.add_argument(
        "--input",
        nargs="+",
        required=True,
        help="episode files, bags, LeRobot datasets and/or folders of them",
    )
    p.add_argument(
        "--fps",
        type=_positive_int,
        default=None,
        metavar="N",
        help="resample every stream onto an N Hz control clock (overrides the mapping's fps)",
    )
    p.add_argument(
        "--max-trim",
        type=_share,
        default=None,
        metavar="F",
        help="multi-rate streams: the share of an episode the common clock may drop where a stream starts "
        "late or ends early (default 0.1, or the mapping's max_trim)",
    )
    p.add_argument(
        "--skip-bad-inputs",
        action="store_true",
        help="convert the rest when an input gives no episode (unreadable, a bag without metadata.yaml, a "
        "file of an unknown type in an input folder): each is listed; without it they are refused",
    )
    _add_target(p)
    _add_context_flags(p)

    p = sub.add_parser(
        "validate",
        help="check a dataset and its physical sanity; non-zero exit listing every problem and finding",
    )
    p.add_argument("root", type=Path)
    p.add_argument("--no-load", action="store_true", help="skip the final LeRobotDataset load")
    p.add_argument(
        "--allow-findings",
        action="store_true",
        help="exit 0 when the only findings are physical-sanity ones (still listed)",
    )

    p = sub.add_parser(
        "info", help="episodes, frames, phase lengths, success rate, hidden-state ranges, context"
    )
    p.add_argument("root", type=Path)
    p.add_argument("--plot", type=Path, default=None, help="also write a PNG summary plot here")

    p = sub.add_parser("subset", help="a new dataset of N demonstrations chosen by seed")
    p.add_argument("src", type=Path)
    p.add_argument("--n", type=int, required=True, help="number of demonstrations (e.g. 5, 10, 20, 50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--include-failed", action="store_true", help="draw from failed episodes too")
    p.add_argument(
        "--first", action="store_true",
        help="the first N in recording order instead of a draw (a DAgger dataset after N demos)",
    )  # fmt: skip
    _add_target(p)
    _add_context_flags(p)

    p = sub.add_parser(
        "strip-context",
        help=f"a copy of a dataset without the legacy column {schema.CONTEXT}",
        description=f"Write a copy of SRC (same episodes, frames, tasks, labels and sidecars) without the "
        f"per-frame episode copy {schema.CONTEXT} that datasets written before the episode table carry "
        "(8x the disk for the door). The policy ignores the column, so this only saves space.",
    )
    p.add_argument("src", type=Path, metavar="SRC", help="the dataset to copy")
    # --root like every command that creates a dataset; --out, its first name, still accepted
    p.add_argument(
        "--root",
        "--out",
        dest="root",
        type=Path,
        required=True,
        help="dataset folder to create (must not exist)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --root")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("add-context", add_help=False)  # removed; no help: not listed
    p.add_argument("rest", nargs=argparse.REMAINDER)

    for name, helptext in (
        ("push", "upload a dataset to a Hub dataset repo"),
        ("pull", "download a dataset from a Hub dataset repo"),
    ):
        p = sub.add_parser(name, help=helptext)
        if name == "push":
            p.add_argument("root", type=Path)
            p.add_argument("--repo-id", required=True, help="owner/name on the Hub")
            p.add_argument("--private", action="store_true")
        else:
            p.add_argument("repo_id", help="owner/name on the Hub")
            p.add_argument("--root", type=Path, required=True)
            p.add_argument("--overwrite", action="store_true")
            p.add_argument("--revision", default=None)
        p.add_argument(
            "--endpoint", default=None, help="Hub endpoint (default: HF_ENDPOINT or huggingface.co)"
        )
        p.add_argument("--token", default=None, help="Hub token (default: HF_TOKEN / cached login)")
        p.add_argument(
            "--remote-dir",
            type=Path,
            default=None,
            help="use a local folder as the remote instead of the Hub (<dir>/<owner>/<name>)",
        )
    return ap


def _remote(args: argparse.Namespace) -> Remote:
    from dataset_tools.hub import FolderRemote, HubRemote

    if args.remote_dir is not None:
        return FolderRemote(args.remote_dir)
    return HubRemote(endpoint=args.endpoint, token=args.token, private=getattr(args, "private", None) or None)


def run(args: argparse.Namespace) -> int:
    cmd = args.command
    if cmd == "record":
        from dataset_tools.record import partial_path, record

        try:
            out = record(
                args.env,
                args.episodes,
                args.root,
                seed=args.seed,
                resume=args.resume,
                keep_failed=args.keep_failed,
                videos=args.videos,
                max_attempts=args.max_attempts,
                progress=not args.no_progress,
                randomize=args.randomize,
                **({} if args.checkpoint_every is None else {"checkpoint_every": args.checkpoint_every}),
                **_target(args),
            )
        except KeyboardInterrupt:
            print(
                f"\ninterrupted: the episodes saved so far are in {partial_path(args.root.absolute())} "
                "(loadable); rerun the same command with --resume to continue",
                file=sys.stderr,
            )
            return 130
        print(f"wrote {out}")
    elif cmd == "convert":
        from dataset_tools.convert import convert

        out = convert(
            args.input,
            args.mapping,
            args.root,
            fps=args.fps,
            max_trim=args.max_trim,
            skip_bad_inputs=args.skip_bad_inputs,
            **_target(args),
        )
        print(f"wrote {out}")
    elif cmd == "validate":
        from dataset_tools.validate import validate

        rep = validate(args.root, load_with_lerobot=not args.no_load)
        print(rep.table())
        if rep.problems:
            print(f"\n{len(rep.problems)} problem(s):", file=sys.stderr)
            for pr in rep.problems:
                print(f"  - {pr}", file=sys.stderr)
        if rep.findings:
            print(f"\n{len(rep.findings)} physical finding(s), each with its likely cause:", file=sys.stderr)
            for pr in rep.findings:
                print(f"  - {pr}", file=sys.stderr)
        if rep.problems or (rep.findings and not args.allow_findings):
            return 1
    elif cmd == "info":
        from dataset_tools.info import format_summary, plot, summarize

        print(format_summary(summarize(args.root)))
        if args.plot is not None:
            print(f"plot: {plot(args.root, args.plot)}")
    elif cmd == "subset":
        from dataset_tools.subset import subset

        out = subset(args.src, args.root, args.n, seed=args.seed, include_failed=args.include_failed,
                     first=args.first, **_target(args))  # fmt: skip
        print(f"wrote {out}")
    elif cmd == "strip-context":
        from dataset_tools.strip_context import strip_context

        out = strip_context(args.src, args.root, overwrite=args.overwrite, progress=not args.no_progress)
        print(f"wrote {out}")
    elif cmd == "add-context":
        print(f"error: add-context was removed: {CONTEXT_REMOVED}.", file=sys.stderr)
        return 2
    elif cmd == "push":
        from dataset_tools.hub import push

        print(f"pushed to {push(args.root, args.repo_id, _remote(args))}")
    elif cmd == "pull":
        from dataset_tools.hub import pull

        print(f"pulled into {pull(args.repo_id, args.root, _remote(args), args.revision, args.overwrite)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not args.verbose:
        logging.getLogger("lerobot").setLevel(logging.WARNING)
        os.environ.setdefault("TQDM_DISABLE", "0")
    _show_notes()
    from dataset_tools.record import RecordError
    from dataset_tools.writer import TargetExistsError

    try:
        return run(args)
    except DatasetInputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (TargetExistsError, FileNotFoundError, RecordError, ValueError, MissingExtraError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

"""seq2seq-select: choose a training run's checkpoint by its plan error on held-out demonstrations.

    lerobot-train --config_path=configs/snap_on_seq2seq.json --dataset.root=data/snap_on \
        --dataset.episodes="[0,1,...,44]" --save_freq=250 --output_dir=outputs/run
    seq2seq-select outputs/run          # -> outputs/run/checkpoints/selected, selection.json, the card

The held-out demonstrations are the dataset's episodes the run did not train on (lerobot_seq2seq.selection).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="seq2seq-select", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("run", type=Path, help="a lerobot-train output folder (its checkpoints/<step> folders)")
    ap.add_argument(
        "--dataset-root",
        type=Path,
        default=None,
        help="the run's training dataset (default: the root in its train_config.json)",
    )
    ap.add_argument(
        "--tolerance",
        default=None,
        help="the skill's tolerance 'mm,deg' of the plan error (default: the snap-on's, "
        "lerobot_seq2seq.selection.DEFAULT_TOLERANCE)",
    )
    ap.add_argument(
        "--all-coordinates",
        action="store_true",
        help="score the error of all 6 pose coordinates (default: the planar x-y distance and yaw)",
    )
    ap.add_argument("--device", default="cpu", help="torch device (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.tolerance is None:
        if not args.run.is_dir():
            ap.error(f"{args.run} is not a folder: expected a lerobot-train output folder")
        return args
    try:
        mm, deg = (float(v) for v in args.tolerance.split(","))
    except ValueError:
        ap.error(f"--tolerance {args.tolerance!r}: expected two numbers 'mm,deg', e.g. 3,1")
    if mm <= 0 or deg <= 0:
        ap.error(f"--tolerance {args.tolerance!r}: both must be > 0")
    args.tolerance = (mm / 1000, math.radians(deg))
    if not args.run.is_dir():
        ap.error(f"{args.run} is not a folder: expected a lerobot-train output folder")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    # after parsing: the selection loads torch and LeRobot (~5 s), which --help and a usage error must not
    from lerobot_seq2seq.selection import DEFAULT_TOLERANCE, select_checkpoint

    try:
        sel = select_checkpoint(
            args.run,
            args.dataset_root,
            args.tolerance or DEFAULT_TOLERANCE,
            args.device,
            planar=not args.all_coordinates,
        )
    except (FileNotFoundError, ValueError) as e:
        print(f"seq2seq-select: {e}", file=sys.stderr)
        return 1
    print(f"{len(sel.held_out_episodes)} held-out demonstrations; plan error of each checkpoint:")
    for c in sel.candidates:
        mark = "  <- selected" if c.step == sel.selected_step else ""
        print(
            f"  step {c.step:>7}: score {c.score:.3f}, position {c.position_mm_median:.2f} mm "
            f"(p90 {c.position_mm_p90:.2f}), rotation {c.rotation_deg_median:.2f} deg "
            f"(p90 {c.rotation_deg_p90:.2f}){mark}"
        )
    print(f"selected: {args.run / 'checkpoints' / 'selected'} -> step {sel.selected_step}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

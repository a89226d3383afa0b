"""What the experiment scripts share beyond lerobot_seq2seq.exp.runs (the steps, imported from there for
the scripts' convenience): their common command-line flags."""

from __future__ import annotations

from typing import Any

from lerobot_seq2seq.exp.runs import (
    SeedSummary,
    checkpoints,
    dataset,
    evaluated,
    last_checkpoint,
    log,
    randomize_suffix,
    rate_of,
    seed_results,
    train_and_evaluate,
    trained,
)

__all__ = [
    "SeedSummary",
    "add_training_arguments",
    "checkpoints",
    "dataset",
    "evaluated",
    "last_checkpoint",
    "log",
    "randomize_suffix",
    "rate_of",
    "seed_results",
    "train_and_evaluate",
    "trained",
]


def add_training_arguments(ap: Any) -> None:
    """The training and evaluation flags every experiment shares (argparse parser `ap`)."""
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--eval-episodes", type=int, default=200)
    ap.add_argument("--seeds", type=int, default=3, help="training seeds per variant (1000, 1001, 1002)")

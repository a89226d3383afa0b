"""Robustness report: checkpoints and the expert under each sensor / dynamics factor alone and all together,
plus the paper's repeatability test (Table II: 20 episodes at each of 3 fixed poses).

    python experiments/robustness.py --env door_open --policy outputs/exp/door_open/runs/seq2seq \
        --out outputs/exp/door_open/robustness

`--policy` is a checkpoint folder, or a folder of runs `seed*/checkpoints/last/pretrained_model` (the three
training seeds of experiments/table.py). Every cell is `--episodes` (200) held-out episodes of seq2seq-eval
with `--randomize <cell>`: off, each factor of sim_envs/randomization.py at its realistic value, and
`realistic` (all of them). The expert runs the same cells. Writes `robustness.md`, `robustness.json` and
`robustness.png` into `--out`; resumable (finished cells are skipped). `--policy-set KEY=VALUE` evaluates
the checkpoints with a run-time setting of their config (e.g. observation_latency_steps=1, the latency the
robot is known to have); the repeatability test then runs under `--repeat-randomize` (default off: a
setting for a latency the env does not have is a wrong setting, so pass `--repeat-randomize latency` with
it).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import SeedSummary, checkpoints, evaluated, randomize_suffix, rate_of

import sim_envs
from lerobot_seq2seq.harness.rollout import parse_overrides
from sim_envs.randomization import FACTORS

CELLS = ("off", *FACTORS, "realistic")


def fixed_poses(task: str) -> list[list[float]]:
    """Three poses of the hidden object: the middle of its range and two points 60% of the way to opposite
    corners (the paper's three fixed rail poses)."""
    spec = sim_envs.get_task(task)
    lo, hi = np.asarray(spec.hidden_low), np.asarray(spec.hidden_high)
    mid = (lo + hi) / 2
    return [mid.tolist(), (mid + 0.6 * (hi - mid)).tolist(), (mid + 0.6 * (lo - mid) * [1, -1, 1]).tolist()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="door_open")
    ap.add_argument("--policy", type=Path, required=True)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument(
        "--repeat-episodes", type=int, default=20, help="episodes per fixed pose (0: no repeatability test)"
    )
    ap.add_argument("--cells", default=",".join(CELLS), help="randomization cells (comma-separated)")
    ap.add_argument(
        "--policy-set", action="append", default=[], metavar="KEY=VALUE",
        help="a run-time setting of the checkpoints' policy config (seq2seq-eval --policy.set), e.g. "
        "observation_latency_steps=1; repeatable; the expert runs as always",
    )  # fmt: skip
    ap.add_argument(
        "--repeat-randomize", default="off", metavar="CELL",
        help="the randomization of the repeatability episodes (default off)",
    )  # fmt: skip
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    overrides = parse_overrides(args.policy_set)
    cells = [c for c in args.cells.split(",") if c]
    policies: dict[str, str | Path] = {"expert": "expert", **checkpoints(args.policy)}
    # the checkpoints' run-time settings (the expert runs as always)
    run_time = {label: ({"policy_overrides": overrides} if overrides and label != "expert" else {})
                for label in policies}  # fmt: skip
    table: dict[str, dict[str, Any]] = {}
    for label, policy in policies.items():
        for cell in cells:
            res = evaluated(
                policy, args.env, args.out / label / cell, args.episodes, randomize=cell, **run_time[label]
            )
            table.setdefault(cell, {})[label] = rate_of(res)
    repeat: dict[str, dict[str, Any]] = {}
    suffix = randomize_suffix(args.repeat_randomize)
    for k, pose in enumerate(fixed_poses(args.env) if args.repeat_episodes > 0 else []):  # 0: none
        for label, policy in policies.items():
            where = args.out / label / f"pose{k}{suffix}"
            res = evaluated(policy, args.env, where, args.repeat_episodes, hidden_state=pose,
                            randomize=args.repeat_randomize, **run_time[label])  # fmt: skip
            repeat.setdefault(f"pose{k}", {"pose": pose})[label] = rate_of(res)
    write(args, policies, cells, table, repeat)
    return 0


def write(
    args: argparse.Namespace, policies: dict[str, Any], cells: list[str], table: dict, repeat: dict
) -> None:
    seeds = [p for p in policies if p != "expert"]
    lines = [
        f"# Robustness on {args.env}: {args.episodes} held-out episodes per cell; checkpoints "
        f"{', '.join(seeds)}",
        "",
        "| randomization | expert | "
        + " | ".join(seeds)
        + " | learned: mean ± std | gap to expert (points) |",
        "|---|---|" + "---|" * len(seeds) + "---|---|",
    ]
    out: dict[str, Any] = {"env": args.env, "cells": {}, "repeatability": {}}
    for cell in cells:
        row = table[cell]
        s = SeedSummary([row[k] for k in seeds])
        gaps = [100 * (row["expert"].rate - row[k].rate) for k in seeds]
        lines.append(
            f"| {cell} | {100 * row['expert'].rate:.1f} | "
            + " | ".join(f"{100 * row[k].rate:.1f}" for k in seeds)
            + f" | {100 * s.mean:.1f} ± {100 * s.std:.1f} | {max(gaps):+.1f} (worst seed) |"
        )
        out["cells"][cell] = {
            k: {"successes": r.successes, "n": r.n, "ci95": [r.low, r.high]} for k, r in row.items()
        }
    if repeat:  # --repeat-episodes 0: no repeatability test
        lines += [
            "",
            f"Repeatability: {args.repeat_episodes} episodes at each fixed pose (x m, y m, yaw rad); "
            f"randomization {args.repeat_randomize}"
            + (f"; checkpoints told {', '.join(args.policy_set)}" if args.policy_set else ""),
            "",
        ]
        lines += ["| pose | expert | " + " | ".join(seeds) + " |", "|---|---|" + "---|" * len(seeds)]
        for name, row in repeat.items():
            pose = ", ".join(f"{v:.3f}" for v in row["pose"])
            lines.append(
                f"| {name} ({pose}) | {row['expert'].successes}/{row['expert'].n} | "
                + " | ".join(f"{row[k].successes}/{row[k].n}" for k in seeds)
                + " |"
            )
            out["repeatability"][name] = {
                "pose": row["pose"],
                **{k: {"successes": r.successes, "n": r.n} for k, r in row.items() if k != "pose"},
            }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "robustness.md").write_text("\n".join(lines) + "\n")
    (args.out / "robustness.json").write_text(json.dumps(out, indent=2))
    plot(args.out / "robustness.png", args.env, cells, table, seeds)
    print("\n".join(lines))


def plot(path: Path, task: str, cells: list[str], table: dict, seeds: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(cells))
    fig, ax = plt.subplots(figsize=(1.0 * len(cells) + 2, 3.6))
    expert = [100 * table[c]["expert"].rate for c in cells]
    ax.bar(x, expert, color="0.8", label="expert")
    for k, seed in enumerate(seeds):
        rates = [100 * table[c][seed].rate for c in cells]
        ax.scatter(x + (k - (len(seeds) - 1) / 2) * 0.15, rates, s=18, zorder=3, label=seed)
    ax.set_xticks(x, cells, rotation=30, fontsize=8)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"{task}: success under each perturbation (realistic values), 200 episodes per cell")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

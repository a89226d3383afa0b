"""Table I of the paper on a simulated task: Expert, the blind skill and every learned variant, three training
seeds each, on the same expert demonstrations and the same held-out episodes.

    python experiments/table.py --env snap_on --episodes 50 --steps 1500 --eval-episodes 200 \
        --out outputs/exp/snap_on

Records `--episodes` expert demonstrations (seeds 0..), trains each variant of `--variants` (default:
Table I's, lerobot_seq2seq/variants.py TABLE_VARIANTS) with lerobot-train for each training seed (1000, 1001,
1002), evaluates every checkpoint with seq2seq-eval on `--eval-episodes` held-out seeded episodes (the
same for all), and writes `table.md`, `table.json` and `table.png` into `--out`. Resumable: finished steps
are skipped. `--data-randomize realistic` records the demonstrations under sensor and dynamics
perturbations (train on what the robot will meet; experiments/robustness.py then evaluates the runs).
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import sim_envs
from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate, write_outputs
from lerobot_seq2seq.harness.rollout import ExpertPolicy
from lerobot_seq2seq.variants import TABLE_VARIANTS, TRAIN_SEEDS, VARIANTS

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (
    SeedSummary,
    add_training_arguments,
    dataset,
    evaluated,
    rate_of,
    seed_results,
    train_and_evaluate,
)


def run(args: argparse.Namespace) -> dict[str, Any]:
    spec = sim_envs.get_task(args.env)
    out = Path(args.out)
    t0 = time.perf_counter()
    data = dataset(spec.name, args.episodes, out, randomize=args.data_randomize)
    rows: dict[str, Any] = {}
    expert = evaluated("expert", spec.name, out / "evals" / "expert", args.eval_episodes)
    rows["Expert"] = {"kind": "reference", "summary": expert["summary"], "rate": rate_of(expert)}
    blind = evaluate_blind(spec.name, out, args.eval_episodes)
    rows["Blind skill"] = {"kind": "reference", "summary": blind["summary"], "rate": rate_of(blind)}
    names = (
        list(TABLE_VARIANTS) if args.variants == "table" else [v.strip() for v in args.variants.split(",")]
    )
    for name in names:
        train_and_evaluate(spec.name, VARIANTS[name], data, out, args.steps, args.eval_episodes, args.seeds)
    # The table holds every variant evaluated in this folder so far (this run's and earlier runs'), in order.
    for name, variant in VARIANTS.items():
        row = learned_row(out, variant, args.seeds)
        if row is not None:
            rows[name] = row
    write(out, spec, args, rows, time.perf_counter() - t0)
    return rows


def learned_row(out: Path, variant: Any, n_seeds: int) -> dict[str, Any] | None:
    """A variant's row from its evaluations on disk (None unless every training seed is evaluated)."""
    seeds = TRAIN_SEEDS[:n_seeds]
    results = seed_results(out, variant, n_seeds)
    walls = [out / "runs" / variant.folder / f"seed{seed}" / "wall_time_s.txt" for seed in seeds]
    if results is None or not all(w.is_file() for w in walls):
        return None
    runs = [
        {"seed": seed, "summary": res["summary"], "train_wall_s": float(wall.read_text())}
        for seed, res, wall in zip(seeds, results, walls, strict=True)
    ]
    return {"kind": "learned", "seeds": SeedSummary([rate_of(r) for r in results]), "runs": runs}


def evaluate_blind(task: str, out: Path, episodes: int) -> dict[str, Any]:
    """The task's skill planned at the nominal pose after the expert's exploration (touch ignored)."""
    target = out / "evals" / "blind"
    if (target / "eval_info.json").is_file():
        result: dict[str, Any] = json.loads((target / "eval_info.json").read_text())
        return result
    res = evaluate(EvalConfig(policy_path="expert", env=task, episodes=episodes, progress=False),
                   policy=ExpertPolicy(task, blind=True))  # fmt: skip
    write_outputs(target, res)
    return res


def write(out: Path, spec: Any, args: argparse.Namespace, rows: dict[str, Any], wall: float) -> None:
    lines = [
        f"# Table I on {spec.name}: {args.episodes} expert demonstrations, {args.eval_episodes} held-out "
        f"episodes, {args.steps} training steps, training seeds "
        f"{', '.join(map(str, TRAIN_SEEDS[: args.seeds]))}",
        "",
        "| policy | success, %: mean ± std over seeds (each seed) | each seed [95% Wilson CI] | train time |",
        "|---|---|---|---|",
    ]
    for name, row in rows.items():
        if row["kind"] == "reference":
            r = row["rate"]
            lines.append(f"| {name} | **{100 * r.rate:.1f}** | {r} | - |")
        else:
            s: SeedSummary = row["seeds"]
            cis = "<br>".join(str(r) for r in s.rates)
            walls = ", ".join(f"{run['train_wall_s'] / 60:.1f}" for run in row["runs"])
            lines.append(f"| {name} | {s.markdown()} | {cis} | {walls} min |")
    lines += ["", f"Wall time of this run (skipped steps excluded): {wall / 60:.1f} min."]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    payload = {
        name: (
            {"kind": "reference", "summary": row["summary"]}
            if row["kind"] == "reference"
            else {"kind": "learned", **row["seeds"].to_json(), "runs": row["runs"]}
        )
        for name, row in rows.items()
    }
    (out / "table.json").write_text(
        json.dumps({"env": spec.name, "args": vars(args), "rows": payload}, indent=2)
    )
    plot(out / "table.png", spec.name, rows)
    print("\n".join(lines))


def plot(path: Path, task: str, rows: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(rows)
    fig, ax = plt.subplots(figsize=(1.3 * len(names) + 2, 3.8))
    labelled = False
    for i, name in enumerate(names):
        row = rows[name]
        if row["kind"] == "reference":
            r = row["rate"]
            ax.bar(i, 100 * r.rate, color="0.75")
            ax.errorbar(i, 100 * r.rate, yerr=[[100 * (r.rate - r.low)], [100 * (r.high - r.rate)]], c="k")
        else:
            s: SeedSummary = row["seeds"]
            ax.bar(i, 100 * s.mean, color="tab:blue", alpha=0.7)
            pts = [100 * r.rate for r in s.rates]
            label = None if labelled else "each training seed"
            ax.scatter(np.full(len(pts), i), pts, c="k", s=12, zorder=3, label=label)
            labelled = True
    ax.set_xticks(range(len(names)), [textwrap.fill(n, 16) for n in names], fontsize=7)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    title = f"{task}: success over held-out episodes\n(grey: references, 95% CI; blue: mean over seeds)"
    ax.set_title(title, fontsize=9)
    if labelled:
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="snap_on")
    ap.add_argument("--episodes", type=int, default=50)
    add_training_arguments(ap)
    ap.add_argument(
        "--variants",
        default="table",
        help=f"'table' (Table I's rows) or comma-separated among: {', '.join(VARIANTS)}",
    )
    ap.add_argument(
        "--data-randomize",
        default="off",
        metavar="LEVEL",
        help="record the demonstrations under this randomization (sim_envs/randomization.py), in an --out "
        "of its own",
    )
    ap.add_argument("--out", default=None, help="default outputs/exp/<env>")
    args = ap.parse_args(argv)
    args.out = args.out or f"outputs/exp/{args.env}"
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())

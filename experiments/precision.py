"""Issue 26's levers on a task's precision: success beside the planned final via-point's error, per variant.

    python experiments/table.py --env snap_on --variants "Seq2Seq (pose increments)" --out outputs/exp/snap_on
    python experiments/precision.py --env snap_on --out outputs/exp/snap_on \
        --variants "Seq2Seq,Seq2Seq (pose increments)"

For every variant whose three training seeds table.py has trained and evaluated under `--out`, this reads
each seed's success (evals/<variant>/seed<S>/eval_info.json: 200 held-out episodes, 95% Wilson interval) and
measures its plans on `--plan-episodes` held-out episodes (seeds 1,000,000..: the expert's exploration,
the plan's final via-point against the expert's final target, |error| in x, y (mm) and yaw (deg); the
median and the 90th percentile, pooled over the seeds), and writes precision.md / precision.json into
`--out`. A variant with held-out demonstrations (Variant.holdout) is measured at its selected checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_seq2seq.variants import TRAIN_SEEDS, VARIANTS, Variant

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import SeedSummary, evaluated, last_checkpoint, rate_of, seed_results
from pose_diagnosis import held_out_plan_errors

from dataset_tools.writer import write_text_atomic
from lerobot_seq2seq.harness.checkpoints import LeRobotPolicy, load_checkpoint
from lerobot_seq2seq.selection import selected_checkpoint


def seed_checkpoints(out: Path, variant: Variant, n_seeds: int) -> list[Path]:
    """The checkpoint of each training seed: the last, or the selected one of a variant with a hold-out."""
    runs = [out / "runs" / variant.folder / f"seed{seed}" for seed in TRAIN_SEEDS[:n_seeds]]
    return [selected_checkpoint(run) if variant.holdout else last_checkpoint(run) for run in runs]


def ensemble_of(ckpts: list[Path], task: str) -> LeRobotPolicy:
    """The first checkpoint's policy planning with the mean of every checkpoint's plan (set_ensemble)."""
    first, *rest = (LeRobotPolicy(c, task) for c in ckpts)
    first.policy.set_ensemble([r.policy for r in rest])
    first.name = f"ensemble of {len(ckpts)}: {', '.join(map(str, ckpts))}"
    return first


def cached_errors(cache: Path, compute: Any) -> np.ndarray:
    if cache.is_file():
        return np.array(json.loads(cache.read_text()))
    errors = np.asarray(compute())
    write_text_atomic(cache, json.dumps(errors.round(4).tolist()))  # a killed run leaves no half cache
    return errors


def measure(
    out: Path, task: str, name: str, n_seeds: int, episodes: int, eval_episodes: int, ensemble: bool
) -> dict[str, dict[str, Any]]:
    """{row name: row} of `name` (and of its seeds' ensemble with `ensemble`); {} when not yet evaluated."""
    variant = VARIANTS[name]
    results = seed_results(out, variant, n_seeds)
    if results is None:
        print(f"{name}: not every seed is evaluated under {out} (run experiments/table.py first)")
        return {}
    ckpts = seed_checkpoints(out, variant, n_seeds)
    folder = out / "precision" / variant.folder
    errors = cached_errors(  # (S, n, 3)
        folder / f"plan_errors_{episodes}.json",
        lambda: np.stack([held_out_plan_errors(load_checkpoint(c), task, episodes) for c in ckpts]),
    )
    rows = {name: row(SeedSummary([rate_of(r) for r in results]), errors)}
    if ensemble:
        members = ensemble_of(ckpts, task)  # has .pre and .policy, as held_out_plan_errors needs
        res = evaluated(
            ckpts[0],
            task,
            out / "evals" / variant.folder / "ensemble",
            eval_episodes,
            built=members,
            update_card=False,  # the result is the ensemble's, not the first checkpoint's
        )
        ens = cached_errors(
            folder / f"plan_errors_ensemble_{episodes}.json",
            lambda: held_out_plan_errors(members, task, episodes)[None],
        )
        rows[f"{name}, ensemble of the {n_seeds} seeds' plans"] = row(SeedSummary([rate_of(res)]), ens)
    return rows


def row(seeds: SeedSummary, errors: np.ndarray) -> dict[str, Any]:
    pooled = errors.reshape(-1, 3)
    return {
        "seeds": seeds,
        "median": np.median(pooled, axis=0).round(2).tolist(),
        "p90": np.percentile(pooled, 90, axis=0).round(2).tolist(),
        "yaw_median_per_seed": np.median(errors[..., 2], axis=1).round(2).tolist(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="snap_on")
    ap.add_argument("--out", type=Path, default=None, help="table.py's --out (default outputs/exp/<env>)")
    ap.add_argument("--variants", required=True, help=f"comma-separated among: {', '.join(VARIANTS)}")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--plan-episodes", type=int, default=50)
    ap.add_argument("--eval-episodes", type=int, default=200, help="for the ensemble's evaluation")
    ap.add_argument(
        "--ensemble", action="store_true", help="also evaluate each variant's seeds as one ensemble"
    )
    args = ap.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",")]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        ap.error(f"unknown variants {unknown}: expected among {list(VARIANTS)}")
    out = args.out or Path("outputs/exp") / args.env
    rows: dict[str, dict[str, Any]] = {}
    for n in names:
        rows.update(
            measure(out, args.env, n, args.seeds, args.plan_episodes, args.eval_episodes, args.ensemble)
        )
    lines = [
        f"# Precision levers on {args.env} (success over 200 held-out episodes, training seeds "
        f"{', '.join(map(str, TRAIN_SEEDS[: args.seeds]))}; plan error on {args.plan_episodes} held-out "
        "episodes per seed, pooled)",
        "",
        "| variant | success, %: mean ± std (each seed) | final via-point error, median: x mm, y mm, yaw ° "
        "| 90th percentile | median yaw per seed, ° |",
        "|---|---|---|---|---|",
    ]
    for name, m in rows.items():
        med, p90 = m["median"], m["p90"]
        yaws = " / ".join(f"{v:.2f}" for v in m["yaw_median_per_seed"])
        rates = m["seeds"].rates
        success = m["seeds"].markdown() if len(rates) > 1 else f"**{100 * rates[0].rate:.1f}** ({rates[0]})"
        lines.append(
            f"| {name} | {success} | {med[0]:.1f}, {med[1]:.1f}, {med[2]:.2f} "
            f"| {p90[0]:.1f}, {p90[1]:.1f}, {p90[2]:.2f} | {yaws} |"
        )
    (out / "precision.md").write_text("\n".join(lines) + "\n")
    payload = {n: {**m, "seeds": m["seeds"].to_json()} for n, m in rows.items()}
    (out / "precision.json").write_text(json.dumps(payload, indent=2))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

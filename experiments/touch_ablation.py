"""Touch ablation: every learned row of a table folder re-evaluated with the wrench zeroed at the policy's
input, and with realistic F/T noise, beside its clean evaluation, to show which policies use touch and how
clean they need it.

    python experiments/touch_ablation.py --env door_open --out outputs/exp/door_open

Reads the evaluations experiments/table.py left in `--out` (`evals/<variant>/seed*`), evaluates each of
those checkpoints (`runs/<variant>/seed*/checkpoints/last/pretrained_model`) on the same `--episodes`
held-out episodes under two conditions, and writes `touch_ablation.md`, `.json` and `.png` into `--out`
(`touch_ablation_<tag>.*` with `--tag`, for a second table of other variants beside the first):

| condition | what the policy sees |
|---|---|
| clean | the table's own evaluation |
| zero wrench | `observation.state[0:6] = 0` every step (`seq2seq-eval --zero-wrench`); env unchanged |
| noise | the `noise` factor of sim_envs/randomization.py (0.3 N, 0.01 N m white noise per axis and step) |

The expert runs the noise condition too, as the reference under the same sensor. Resumable: finished
evaluations are skipped.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from lerobot_seq2seq.variants import TRAIN_SEEDS, VARIANTS

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import SeedSummary, evaluated, last_checkpoint, rate_of

CONDITIONS: dict[str, dict[str, Any]] = {
    "zero wrench": {"zero_wrench": True},
    "noise": {"randomize": "noise"},
}


def learned_variants(out: Path, n_seeds: int) -> dict[str, dict[int, Path]]:
    """{variant name: {seed: checkpoint}} for every variant whose seeds are all trained and evaluated."""
    found: dict[str, dict[int, Path]] = {}
    for name, variant in VARIANTS.items():
        ckpts = {}
        for seed in TRAIN_SEEDS[:n_seeds]:
            ckpt = last_checkpoint(out / "runs" / variant.folder / f"seed{seed}")
            clean = out / "evals" / variant.folder / f"seed{seed}" / "eval_info.json"
            if (ckpt / "config.json").is_file() and clean.is_file():
                ckpts[seed] = ckpt
        if len(ckpts) == n_seeds:
            found[name] = ckpts
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="door_open")
    ap.add_argument("--out", type=Path, required=True, help="a folder experiments/table.py wrote")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--variants", default="", help="comma-separated variant names (default: every one found)")
    ap.add_argument("--tag", default="", help="write touch_ablation_<tag>.* (default: touch_ablation.*)")
    args = ap.parse_args(argv)
    if args.tag and not args.tag.replace("_", "").replace("-", "").isalnum():
        raise SystemExit(f"--tag {args.tag!r}: expected letters, digits, '-' or '_' (it names files)")
    variants = learned_variants(args.out, args.seeds)
    if args.variants:
        wanted = [v.strip() for v in args.variants.split(",") if v.strip()]
        missing = [v for v in wanted if v not in variants]
        if missing:
            raise SystemExit(
                f"--variants {', '.join(missing)}: not trained and evaluated for {args.seeds} seeds in "
                f"{args.out} (found: {', '.join(variants) or 'none'}); run experiments/table.py first"
            )
        variants = {v: variants[v] for v in wanted}
    if not variants:
        raise SystemExit(
            f"{args.out}: no variant with {args.seeds} evaluated seeds; run experiments/table.py"
        )
    rows: dict[str, dict[str, SeedSummary]] = {}
    for name, ckpts in variants.items():
        folder = VARIANTS[name].folder
        rows[name] = {"clean": SeedSummary()}
        for seed, ckpt in ckpts.items():
            clean = json.loads((args.out / "evals" / folder / f"seed{seed}" / "eval_info.json").read_text())
            rows[name]["clean"].rates.append(rate_of(clean))
            for cond, cfg in CONDITIONS.items():
                where = args.out / "touch" / folder / cond.replace(" ", "_") / f"seed{seed}"
                res = evaluated(ckpt, args.env, where, args.episodes, **cfg)
                rows[name].setdefault(cond, SeedSummary()).rates.append(rate_of(res))
    expert_clean = json.loads((args.out / "evals" / "expert" / "eval_info.json").read_text())
    expert_noise = evaluated("expert", args.env, args.out / "touch" / "expert" / "noise", args.episodes,
                             randomize="noise")  # fmt: skip
    blind = args.out / "evals" / "blind" / "eval_info.json"  # experiments/table.py's blind-skill row
    blind_rate = rate_of(json.loads(blind.read_text())).rate if blind.is_file() else None
    write(args, rows, rate_of(expert_clean), rate_of(expert_noise), blind_rate)
    return 0


def write(
    args: argparse.Namespace,
    rows: dict[str, dict[str, SeedSummary]],
    clean: Any,
    noise: Any,
    blind: float | None,
) -> None:
    conds = ["clean", *CONDITIONS]
    lines = [
        f"# Touch ablation on {args.env}: {args.episodes} held-out episodes per cell, mean ± std over "
        f"{args.seeds} training seeds (per seed)",
        "",
        "| policy | " + " | ".join(conds) + " |",
        "|---|" + "---|" * len(conds),
        f"| Expert | {100 * clean.rate:.1f} | - | {100 * noise.rate:.1f} |",
    ]
    out: dict[str, Any] = {"env": args.env, "episodes": args.episodes, "rows": {}}
    for name, row in rows.items():
        lines.append(f"| {name} | " + " | ".join(row[c].markdown() for c in conds) + " |")
        out["rows"][name] = {c: row[c].to_json() for c in conds}
    out["expert"] = {"clean": clean.rate, "noise": noise.rate}
    stem = f"touch_ablation_{args.tag}" if args.tag else "touch_ablation"
    (args.out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    (args.out / f"{stem}.json").write_text(json.dumps(out, indent=2))
    plot(args.out / f"{stem}.png", args.env, rows, conds, blind)
    print("\n".join(lines))


def plot(
    path: Path, task: str, rows: dict[str, dict[str, SeedSummary]], conds: list[str], blind: float | None
) -> None:
    """Bars per policy and condition (mean ± std over seeds); the blind skill's rate as a dashed line."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.arange(len(rows))
    width = 0.8 / len(conds)
    fig, ax = plt.subplots(figsize=(1.6 * len(rows) + 2, 4.0))
    for k, cond in enumerate(conds):
        means = [100 * rows[n][cond].mean for n in rows]
        stds = [100 * rows[n][cond].std for n in rows]
        ax.bar(x + (k - (len(conds) - 1) / 2) * width, means, width, yerr=stds, capsize=3, label=cond)
    if blind is not None:
        ax.axhline(100 * blind, color="0.3", linestyle="--", linewidth=1, label="blind skill")
    ax.set_xticks(x, [textwrap.fill(n, 18) for n in rows], fontsize=8)
    ax.set_ylabel("success (%), mean ± std over seeds")
    ax.set_ylim(0, 105)
    ax.set_title(f"{task}: touch ablation")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

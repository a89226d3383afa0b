"""How many demonstrations the method needs (the paper's Fig. 8a) and how many interaction steps it costs
(the Seq2Seq curve of Fig. 5): plain expert demonstrations against DAgger-collected ones, three training
seeds.

    python experiments/demos_vs_success.py --env door_open --demos 5,10,20,50,100,200 \
        --dagger-seeds 3 --out outputs/exp/door_open/demos

Plain: nested datasets (demonstrations with recording seeds 0..n-1, so each holds the smaller ones), each of
`--variants` (lerobot_seq2seq/variants; default Seq2Seq) trained on each for each training seed, evaluated on
`--eval-episodes` held-out episodes. Interaction steps of a plain point: the env steps of its n expert
episodes. DAgger: one `seq2seq-dagger` run per training seed (5 expert demonstrations, then the policy
explores, plans, and the expert corrects its failed skills, up to `--max-demos`, stopping after 10
consecutive successes), collection only, by the first of `--variants`; its dataset is then trained as each
variant exactly like a plain point (the same steps, seed and code), so the two differ only in their data
("dagger"), and the run's own last fine-tuned checkpoint is evaluated too ("dagger (last fine-tune)");
`dagger_state.json` gives demos and interaction steps.

Writes `demos_vs_success.csv` (method, variant, demos, training seed, interaction steps, successes, episodes,
Wilson interval) and `demos_vs_success.png` (success against demonstrations and against interaction steps,
mean and spread over seeds), and the interaction-steps curves in the RL baselines' curve format
(`curve_<method>_<variant>.csv`, lerobot_seq2seq/baselines/curves.py), so that `seq2seq-rl plot --logx` draws
them with the RL curves on the same axes (the paper's Fig. 5): plain, one row per number of demonstrations
(success pooled over the training seeds' episodes, with its Wilson interval); DAgger the same, one row per
number of demonstrations (the runs' last, and each of `--dagger-sizes`: a run's dataset as it stood after N
demonstrations, its first N episodes, trained like the rest, and its fine-tuned checkpoint after N).
Their `wall_s` is NaN: the imitation points' time is not measured on that axis. Resumable: finished steps
are skipped.

`--include CSV` (repeatable) adds the rows of an earlier sweep's `demos_vs_success.csv` to this one's CSV,
figure and curves, e.g. plain points measured by another command whose runs are gone; a row both measured
(same method, variant, demos and training seed) must agree, else every disagreement is listed and nothing is
written. `--publish NAME` also writes them where docs/results.md cites them:
`docs/results/demos_vs_success_NAME.{csv,png}` and `docs/results/curves/NAME_<method>_<variant>.csv`
(which experiments/rl_figures.py draws as Fig. 5).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools.subset import subset
from dataset_tools.writer import write_text_atomic
from lerobot_seq2seq.baselines.curves import COLUMNS as CURVE_COLUMNS
from lerobot_seq2seq.baselines.curves import CurvePoint
from lerobot_seq2seq.harness.training import config_for
from lerobot_seq2seq.scripts.stats import SuccessRate
from lerobot_seq2seq.variants import TRAIN_SEEDS, VARIANTS

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (
    add_training_arguments,
    dataset,
    evaluated,
    last_checkpoint,
    log,
    rate_of,
    train_and_evaluate,
    trained,
)

COLUMNS = ("method", "variant", "demos", "train_seed", "interaction_steps", "successes", "episodes",
           "rate", "ci95_low", "ci95_high")  # fmt: skip


LABELS = {
    "plain": "expert demos",
    "dagger": "DAgger data, trained like the plain points",
    "dagger (last fine-tune)": "DAgger, the fine-tuned checkpoint that collected it",
}


def point(method: str, variant: str, demos: int, seed: int, steps: int, r: Any) -> dict[str, Any]:
    """One CSV row: a trained policy's success (`r`, a SuccessRate) and what its data cost."""
    values = (method, variant, demos, seed, steps, r.successes, r.n, r.rate, r.low, r.high)
    return dict(zip(COLUMNS, values, strict=True))


KEY = ("method", "variant", "demos", "train_seed")  # one measured point
INTS = ("demos", "train_seed", "interaction_steps", "successes", "episodes")


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a `demos_vs_success.csv` (this script's COLUMNS), typed as `point` makes them; every
    malformed row is named at once."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise SystemExit(
                f"--include {path}: expected a demos_vs_success.csv with columns {', '.join(COLUMNS)}; "
                f"it lacks {', '.join(missing)}"
            )
        rows, bad = [], []
        for line, r in enumerate(reader, start=2):
            try:
                rows.append({c: r[c] if c in ("method", "variant") else (int if c in INTS else float)(r[c])
                             for c in COLUMNS})  # fmt: skip
            except (TypeError, ValueError) as e:
                bad.append(f"line {line}: {e}")
    if bad:
        raise SystemExit(f"--include {path}: expected numbers in {', '.join(COLUMNS[2:])}; " + "; ".join(bad))
    return rows


def merged(
    rows: list[dict[str, Any]], includes: list[tuple[str, list[dict[str, Any]]]]
) -> list[dict[str, Any]]:
    """`rows` and the rows of each of `includes` ((its CSV's name, `read_rows` of it)), one per point (KEY),
    plain points first: a point measured twice must agree (same interaction steps, successes and episodes);
    every disagreement is listed at once."""
    out: dict[tuple[Any, ...], dict[str, Any]] = {}
    where: dict[tuple[Any, ...], str] = {}
    conflicts = []
    for source, rs in [("this sweep", rows), *includes]:
        for r in rs:
            key = tuple(r[k] for k in KEY)
            if key not in out:
                out[key], where[key] = r, source
                continue
            a, b = out[key], r
            diff = [c for c in ("interaction_steps", "successes", "episodes") if int(a[c]) != int(b[c])]
            if diff:
                conflicts.append(
                    f"{dict(zip(KEY, key, strict=True))}: "
                    + ", ".join(f"{c} {a[c]} ({where[key]}) against {b[c]} ({source})" for c in diff)
                )
    if conflicts:
        raise SystemExit(
            f"--include: {len(conflicts)} point(s) measured twice disagree; expected the same runs' "
            "numbers (drop one of the CSVs or re-run the point):\n  " + "\n  ".join(conflicts)
        )
    order = {"plain": 0, "dagger": 1}  # then "dagger (last fine-tune)"
    return sorted(
        out.values(), key=lambda r: (order.get(r["method"], 2), r["variant"], r["demos"], r["train_seed"])
    )


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Replaced atomically (write_text_atomic): an interrupted write leaves the old file whole."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(rows)
    write_text_atomic(path, buf.getvalue())


def publish(root: Path, name: str, out: Path, curves: list[Path]) -> list[Path]:
    """Copy the sweep's CSV, figure and curves to where docs/results.md cites them (see the docstring)."""
    res = root / "docs" / "results"
    (res / "curves").mkdir(parents=True, exist_ok=True)
    pairs = [(out / "demos_vs_success.csv", res / f"demos_vs_success_{name}.csv"),
             (out / "demos_vs_success.png", res / f"demos_vs_success_{name}.png")]  # fmt: skip
    pairs += [(c, res / "curves" / c.name.replace("curve_", f"{name}_", 1)) for c in curves]
    for src, dst in pairs:
        shutil.copyfile(src, dst)
    return [dst for _, dst in pairs]


def episode_steps(root: Path) -> int:
    """Env steps spent on the dataset's episodes (its frames: one per control step)."""
    return int(json.loads((root / "meta" / "info.json").read_text())["total_frames"])


def plain(args: argparse.Namespace, out: Path) -> list[dict[str, Any]]:
    rows = []
    for n in args.demos:
        data = dataset(args.env, n, out)
        for name in args.variants:
            results = train_and_evaluate(
                args.env, VARIANTS[name], data, out / f"n{n}", args.steps, args.eval_episodes, args.seeds
            )
            for seed, res in zip(TRAIN_SEEDS, results, strict=False):
                rows.append(point("plain", name, n, seed, episode_steps(data), rate_of(res)))
    return rows


def dagger(args: argparse.Namespace, out: Path) -> list[dict[str, Any]]:
    """One seq2seq-dagger run per training seed (collection only: `--final-steps 0`; its policy is the first
    of `--variants`: config and overrides), then its dataset trained as each of `--variants` exactly like a
    plain point (same steps, seed and code: `trained`), so that the two differ only in their data; the run's
    last fine-tuned checkpoint is evaluated too ("dagger (last fine-tune)", the collecting variant)."""
    rows = []
    collector = VARIANTS[args.variants[0]]  # the policy that explores, plans and is corrected
    for seed in TRAIN_SEEDS[: args.dagger_seeds]:
        run = out / "dagger" / f"seed{seed}"
        state = run / "output" / "dagger_state.json"
        done = state.is_file() and bool(json.loads(state.read_text()).get("stop_reason"))
        if not done:
            cmd = [sys.executable, "-m", "lerobot_seq2seq.scripts.dagger", "--env", args.env,
                   "--root", str(run / "data"), "--output-dir", str(run / "output"),
                   "--max-demos", str(args.max_demos), "--finetune-steps", str(args.finetune_steps),
                   "--initial-steps", str(args.steps), "--final-steps", "0", f"--seed={seed}",
                   "--no-progress", "--no-validate", *(["--resume"] if state.is_file() else []),
                   "--config", str(config_for(args.env, collector.config)), *collector.overrides]  # fmt: skip
            log(f"DAgger seed {seed}: {' '.join(cmd)}")
            subprocess.run(cmd, check=True)
        st = json.loads(state.read_text())
        # (demos, interaction steps, dataset, the fine-tuned checkpoint that had collected it, its eval, the
        # scratch trainings' folder): each of --dagger-sizes (the dataset's first n episodes; the checkpoint
        # after n demos, dagger.py's train/demos_NNN), then the whole run
        points = [
            (n, steps_after(st, n), run / f"data_first{n:03d}",
             last_checkpoint(run / "output" / "train" / f"demos_{n:03d}"), run / f"eval_first{n:03d}",
             out / "dagger_scratch" / f"first{n:03d}")
            for n in args.dagger_sizes if n < st["demos"]
        ]  # fmt: skip
        points.append((st["demos"], int(st["interaction_steps"]), run / "data", Path(st["checkpoint"]),
                       run / "eval", out / "dagger_scratch"))  # fmt: skip
        for n, steps, data, ckpt, ev, scratch in points:
            if data != run / "data" and not (data / "meta" / "info.json").is_file():
                subset(run / "data", data, n, first=True, overwrite=True)  # the dataset after n demos
            last = rate_of(evaluated(ckpt, args.env, ev, args.eval_episodes))
            rows.append(point("dagger (last fine-tune)", collector.name, n, seed, steps, last))
            for name in args.variants:
                v = VARIANTS[name]
                ckpt = trained(args.env, v, seed, data, scratch, args.steps)
                r = rate_of(
                    evaluated(
                        ckpt, args.env, scratch / "evals" / v.folder / f"seed{seed}", args.eval_episodes
                    )
                )
                rows.append(point("dagger", v.name, n, seed, steps, r))
                log(f"DAgger seed {seed}, trained as {v.name}: {n} demos, {steps} steps: {r}")
            log(f"DAgger seed {seed}: its fine-tuned checkpoint after {n} demos {last}")
    return rows


def steps_after(state: dict[str, Any], n: int) -> int:
    """Interaction steps a DAgger run (its `dagger_state.json`) had spent when its dataset held `n` demos."""
    for e in state["log"]:
        if int(e["demos"]) == n:
            return int(e["interaction_steps"])
    have = sorted(int(e["demos"]) for e in state["log"])
    raise SystemExit(
        f"--dagger-sizes {n}: the DAgger run logged datasets of {have[0]}-{have[-1]} demos, not {n}; "
        f"expected sizes above --initial-explorations ({state.get('initial_explorations')})"
    )


def write_curves(out: Path, rows: list[dict[str, Any]]) -> list[Path]:
    """`curve_<method>_<variant>.csv` per (method, variant), in the RL curves' format (see the docstring)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["variant"]), []).append(r)
    written = []
    for (method, variant), rs in groups.items():
        by_n: dict[int, list[dict[str, Any]]] = {}  # one point per number of demonstrations, seeds pooled
        for r in rs:
            by_n.setdefault(int(r["demos"]), []).append(r)
        pooled = [by_n[n] for n in sorted(by_n)]
        points = []
        for group in pooled:
            sr = SuccessRate.of(
                sum(int(r["successes"]) for r in group), sum(int(r["episodes"]) for r in group)
            )
            steps = round(float(np.mean([int(r["interaction_steps"]) for r in group])))
            points.append(CurvePoint(steps, sr.rate, sr.low, sr.high, sr.n, float("nan")))
        slug = "_".join(
            f"{method} {variant}".lower().replace("-", " ").replace("(", "").replace(")", "").split()
        )
        path = out / f"curve_{slug}.csv"
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
            w.writeheader()
            w.writerows(asdict(p) for p in points)
        written.append(path)
    return written


def plot(path: Path, task: str, rows: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    groups: dict[tuple[str, str], dict[int, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["variant"]), {}).setdefault(int(r["demos"]), []).append(r)
    colors: dict[str, str] = {}  # variant -> the colour of its plain curve (its DAgger points share it)
    for (method, variant), by_n in sorted(groups.items(), key=lambda g: g[0][0].startswith("dagger")):
        label = f"{variant} ({LABELS[method]})"
        if method.startswith("dagger"):  # one point per seed: its own number of demos and steps
            pts = [r for rs in by_n.values() for r in rs]
            color = colors.setdefault(variant, f"C{len(colors)}")  # a variant without a plain curve: its own
            for ax, key in zip(axes, ("demos", "interaction_steps"), strict=True):
                ax.scatter(
                    [r[key] for r in pts],
                    [100 * r["rate"] for r in pts],
                    marker="*" if method == "dagger" else "x",
                    s=60,
                    label=label,
                    color=color,
                )
            continue
        ns = sorted(by_n)
        mean = np.array([np.mean([r["rate"] for r in by_n[n]]) for n in ns]) * 100
        lo = np.array([min(r["rate"] for r in by_n[n]) for n in ns]) * 100
        hi = np.array([max(r["rate"] for r in by_n[n]) for n in ns]) * 100
        steps = [np.mean([r["interaction_steps"] for r in by_n[n]]) for n in ns]
        for ax, x in zip(axes, (ns, steps), strict=True):
            (line,) = ax.plot(x, mean, "o-", label=label, color=colors.get(variant))
            ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color())
            colors[variant] = line.get_color()
    axes[0].set_xlabel("demonstrations")
    axes[1].set_xlabel("environment interaction steps to collect them")
    demo_counts = sorted({int(r["demos"]) for r in rows})
    for ax in axes:
        ax.set_xscale("log")
    axes[0].set_xticks(demo_counts, [str(n) for n in demo_counts])
    axes[0].minorticks_off()
    axes[1].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # no "3x10^2" labels
    for ax in axes:
        ax.set_ylabel("success (%)")
        ax.set_ylim(0, 105)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=2)  # below both: no curve under it
    fig.suptitle(
        f"{task}: success over held-out episodes (mean and range over 3 training seeds)", fontsize=10
    )
    fig.tight_layout(rect=(0, 0.05 + 0.035 * ((len(labels) + 1) // 2), 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="door_open")
    ap.add_argument(
        "--demos", default="5,10,20,50,100,200", type=lambda s: [int(v) for v in s.split(",") if v.strip()],
        help="plain points: numbers of expert demonstrations ('': none, the DAgger runs only)",
    )  # fmt: skip
    ap.add_argument(
        "--variants", default="Seq2Seq", type=lambda s: [v.strip() for v in s.split(",") if v.strip()],
        help="comma-separated variants of lerobot_seq2seq.variants, e.g. 'Seq2Seq,Seq2Seq-Oracle'; the "
        "DAgger data are trained as the first",
    )  # fmt: skip
    add_training_arguments(ap)
    ap.add_argument("--dagger-seeds", type=int, default=3, help="DAgger runs (0: none)")
    ap.add_argument("--max-demos", type=int, default=50)
    ap.add_argument(
        "--dagger-sizes", default="", type=lambda s: [int(v) for v in s.split(",") if v.strip()],
        help="also train each DAgger run's dataset as it stood after these numbers of demos, e.g. '10,20'",
    )  # fmt: skip
    ap.add_argument("--finetune-steps", type=int, default=300)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--include", type=Path, action="append", default=[],
        help="also draw the rows of this earlier demos_vs_success.csv (repeatable; see the docstring)",
    )  # fmt: skip
    ap.add_argument(
        "--publish", metavar="NAME",
        help="also write docs/results/demos_vs_success_NAME.{csv,png} and docs/results/curves/NAME_*.csv",
    )  # fmt: skip
    args = ap.parse_args(argv)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown or not args.variants:
        ap.error(f"--variants {unknown or args.variants}: expected some of {', '.join(VARIANTS)}")
    absent = [str(p) for p in args.include if not p.is_file()]
    if absent:
        ap.error(f"--include: no such file {', '.join(absent)}; expected a demos_vs_success.csv")
    earlier = [(str(p), read_rows(p)) for p in args.include]  # a malformed CSV fails before any training
    args.out.mkdir(parents=True, exist_ok=True)
    rows = plain(args, args.out) + (dagger(args, args.out) if args.dagger_seeds else [])
    rows = merged(rows, earlier)
    write_csv(args.out / "demos_vs_success.csv", rows)
    plot(args.out / "demos_vs_success.png", args.env, rows)
    curves = write_curves(args.out, rows)
    log(f"wrote {args.out / 'demos_vs_success.csv'}, .png and {', '.join(c.name for c in curves)}")
    if args.publish:
        root = Path(__file__).resolve().parents[1]
        log(
            "published "
            + ", ".join(str(p.relative_to(root)) for p in publish(root, args.publish, args.out, curves))
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

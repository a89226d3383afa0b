"""The steps every experiment is made of: the recorded dataset, training runs with lerobot-train, evaluations
with seq2seq-eval, and their summaries over training seeds (seq2seq-exp and experiments/ use them). Each step
is skipped when its output exists, so an interrupted experiment resumes where it stopped (delete a run's
folder to redo it).

Layout under an experiment's `--out` folder:
    data/<task>_n<N>/                   the recorded expert dataset
    runs/<variant>/seed<S>/             lerobot-train's output (checkpoints/last/pretrained_model)
    evals/<variant>/seed<S>/<cell>/     seq2seq-eval's eval_info.json and eval_table.md
"""

from __future__ import annotations

import json
import shutil
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dataset_tools.reader import load_info
from dataset_tools.record import record
from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate
from lerobot_seq2seq.harness.training import config_for, train
from lerobot_seq2seq.scripts.stats import SuccessRate
from lerobot_seq2seq.selection import SELECTION_FILE, select_checkpoint, selected_checkpoint
from lerobot_seq2seq.variants import TRAIN_SEEDS, Variant


def last_checkpoint(run: Path) -> Path:
    """The pretrained_model folder lerobot-train leaves in its output folder `run`."""
    return run / "checkpoints" / "last" / "pretrained_model"


def checkpoints(path: Path) -> dict[str, Path]:
    """{label: pretrained_model folder} of a checkpoint, or of a folder of seed runs."""
    if (path / "config.json").is_file():
        return {path.name: path}
    found = {
        run.name: last_checkpoint(run)
        for run in sorted(path.glob("seed*"))
        if (last_checkpoint(run) / "config.json").is_file()
    }
    if not found:
        raise SystemExit(
            f"--policy {path}: no config.json there and no seed*/checkpoints/last/pretrained_model"
        )
    return found


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def randomize_suffix(randomize: str) -> str:
    """The folder-name suffix of a randomization level ("" for off; factors joined by "+")."""
    return "" if randomize == "off" else f"_{randomize.replace(',', '+')}"


def dataset(task: str, episodes: int, out: Path, seed: int = 0, randomize: str = "off") -> Path:
    """The expert dataset of `episodes` demonstrations (recorded once, resumed if interrupted)."""
    suffix = randomize_suffix(randomize)
    root = out / "data" / f"{task}_n{episodes}{suffix}"
    if (root / "meta" / "info.json").is_file() and not (root.parent / f"{root.name}.partial").exists():
        return root
    resume = (root.parent / f"{root.name}.partial").exists()
    log(f"recording {episodes} expert demonstrations of {task} -> {root}")
    kwargs: dict[str, Any] = {"randomize": randomize} if randomize != "off" else {}
    record(task, episodes, root, seed=seed, resume=resume, progress=False, **kwargs)
    return root


def trained(task: str, variant: Variant, seed: int, data: Path, out: Path, steps: int) -> Path:
    """The checkpoint of `variant` trained with `seed` on `data` (trained once; the variant's own step count
    when it has one)."""
    steps = variant.steps or steps
    run = out / "runs" / variant.folder / f"seed{seed}"
    ckpt = last_checkpoint(run)
    if (ckpt / "model.safetensors").is_file():
        return selected(run) if variant.holdout else ckpt
    if run.exists():  # an interrupted run: lerobot-train refuses an existing output folder
        shutil.rmtree(run)
    run.parent.mkdir(parents=True, exist_ok=True)
    log(f"training {variant.name} (seed {seed}, {steps} steps) on {data.name} -> {run}")
    t0 = time.perf_counter()
    extra = [f"--seed={seed}", *variant.overrides]
    if variant.holdout:  # train on the first demonstrations, checkpoints every steps / 6 to choose from
        total = int(load_info(data)["total_episodes"])
        kept = total - max(1, round(variant.holdout * total))
        extra += [f"--dataset.episodes=[{','.join(map(str, range(kept)))}]", f"--save_freq={steps // 6}"]
    train(
        config_for(task, variant.config),
        data,
        run,
        steps,
        None,
        extra,
        quiet=True,
        scheduler=variant.scheduler,
    )
    (run / "wall_time_s.txt").write_text(f"{time.perf_counter() - t0:.1f}\n")
    return selected(run) if variant.holdout else ckpt


def selected(run: Path) -> Path:
    """The checkpoint of `run` with the lowest plan error on its held-out demonstrations (selected once)."""
    if not (run / SELECTION_FILE).is_file():
        sel = select_checkpoint(run)
        log(f"selected step {sel.selected_step} of {run} (held-out plan score {sel.best.score:.3f})")
    return selected_checkpoint(run)


def evaluated(
    policy: str | Path, task: str, out_dir: Path, episodes: int = 200, built: Any = None, **cfg: Any
) -> dict[str, Any]:
    """seq2seq-eval of `policy` (a checkpoint or "expert"; `built`: an already built BatchPolicy to run
    instead, e.g. an ensemble) into `out_dir` (evaluated once)."""
    info = out_dir / "eval_info.json"
    if info.is_file():
        result: dict[str, Any] = json.loads(info.read_text())
        return result
    log(f"evaluating {policy} on {task} ({episodes} episodes{', ' if cfg else ''}"
        f"{', '.join(f'{k}={v}' for k, v in cfg.items())}) -> {out_dir}")  # fmt: skip
    return evaluate(
        EvalConfig(
            policy_path=str(policy),
            env=task,
            episodes=episodes,
            output_dir=str(out_dir),
            progress=False,
            **cfg,
        ),
        policy=built,
    )


def train_and_evaluate(
    task: str, variant: Variant, data: Path, out: Path, steps: int, eval_episodes: int, n_seeds: int
) -> list[dict[str, Any]]:
    """`variant` trained on `data` for each of the first `n_seeds` training seeds (runs/<folder>/seed<S>
    under `out`) and each checkpoint evaluated (evals/<folder>/seed<S>): the eval results, in seed order."""
    results = []
    for seed in TRAIN_SEEDS[:n_seeds]:
        ckpt = trained(task, variant, seed, data, out, steps)
        res = evaluated(ckpt, task, out / "evals" / variant.folder / f"seed{seed}", eval_episodes)
        log(f"{variant.name} on {data.name}, seed {seed}: {res['summary']['summary']}")
        results.append(res)
    return results


def seed_results(out: Path, variant: Variant, n_seeds: int) -> list[dict[str, Any]] | None:
    """The eval results of `variant`'s first `n_seeds` training seeds on disk under `out`
    (evals/<folder>/seed<S>/eval_info.json), in seed order; None unless every one is there."""
    infos = [
        out / "evals" / variant.folder / f"seed{seed}" / "eval_info.json" for seed in TRAIN_SEEDS[:n_seeds]
    ]
    if not all(info.is_file() for info in infos):
        return None
    return [json.loads(info.read_text()) for info in infos]


@dataclass
class SeedSummary:
    """A learned result over training seeds: each seed's success, the mean and the spread."""

    rates: list[SuccessRate] = field(default_factory=list)

    @property
    def mean(self) -> float:
        return statistics.fmean(r.rate for r in self.rates)

    @property
    def std(self) -> float:
        return statistics.stdev(r.rate for r in self.rates) if len(self.rates) > 1 else 0.0

    def markdown(self) -> str:
        per_seed = " / ".join(f"{100 * r.rate:.1f}" for r in self.rates)
        return f"**{100 * self.mean:.1f}** ± {100 * self.std:.1f} ({per_seed})"

    def to_json(self) -> dict[str, Any]:
        return {
            "mean": self.mean,
            "std": self.std,
            "seeds": [
                {"successes": r.successes, "n": r.n, "rate": r.rate, "ci95": [r.low, r.high]}
                for r in self.rates
            ],
        }


def rate_of(result: dict[str, Any]) -> SuccessRate:
    s = result["summary"]
    return SuccessRate.of(int(s["successes"]), int(s["n_episodes"]))

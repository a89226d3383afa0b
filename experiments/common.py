"""What every experiment script shares: the recorded dataset, training runs with lerobot-train, evaluations
with seq2seq-eval, and their summaries over training seeds. Each step is skipped when its output exists, so
an interrupted experiment resumes where it stopped (delete a run's folder to redo it).

Layout under an experiment's `--out` folder:
    data/<task>_n<N>/                   the recorded expert dataset
    runs/<variant>/seed<S>/             lerobot-train's output (checkpoints/last/pretrained_model)
    evals/<variant>/seed<S>/<cell>/     seq2seq-eval's eval_info.json and eval_table.md
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dataset_tools.reader import load_info
from dataset_tools.record import record
from lerobot_seq2seq.configuration_seq2seq import RELEASE_DEFAULTS
from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate
from lerobot_seq2seq.harness.training import config_for, train
from lerobot_seq2seq.scripts.stats import SuccessRate
from lerobot_seq2seq.selection import SELECTION_FILE, select_checkpoint, selected_checkpoint
from lerobot_seq2seq.train_configs import TRAIN_CONFIGS

TRAIN_SEEDS = (1000, 1001, 1002)  # lerobot-train --seed of the three training seeds of every learned result


@dataclass(frozen=True)
class Variant:
    """A learned row: a training config of configs/ (`<task>_<config>.json`, lerobot_seq2seq.train_configs)
    plus overrides."""

    name: str
    config: str
    overrides: tuple[str, ...] = ()
    slug: str = ""
    steps: int | None = None  # None: the experiment's --steps
    scheduler: bool = True  # fit warm-up and decay to the steps (the seq2seq family; not ACT / Diffusion)
    holdout: float = 0.0  # share of the demonstrations held out (the last ones) to select a checkpoint on

    def __post_init__(self) -> None:
        known = [c.variant for c in TRAIN_CONFIGS]
        if self.config not in known:
            raise ValueError(f"Variant {self.name!r}: config {self.config!r}, expected one of {known}")

    @property
    def folder(self) -> str:
        return self.slug or self.config


def pinned(release: str, **fields: Any) -> tuple[str, ...]:
    """lerobot-train flags that pin every field whose default a release changed (configuration_seq2seq.
    RELEASE_DEFAULTS: the sensor zero, the augmentation, the geometry features) to its value in `release`,
    updated with `fields`. Variants measured before the defaults changed pin them, so that their runs on disk
    stay what they were trained as and a rerun trains the same thing."""
    values = {**RELEASE_DEFAULTS[release], **fields}

    def flag(v: Any) -> str:  # a list as JSON (draccus reads it), a string or number as it is
        return json.dumps(v, separators=(",", ":")) if isinstance(v, list) else str(v)

    return tuple(f"--policy.{k}={flag(v)}" for k, v in values.items())


def sensor_zero(**fields: Any) -> tuple[str, ...]:
    """`pinned` to the defaults before 0.2.0 (the absolute wrench, no augmentation, no geometry features),
    updated with `fields`."""
    return pinned("0.1.0", **fields)


ABSOLUTE = sensor_zero()  # the absolute wrench, no augmentation: Seq2SeqConfig's defaults before 0.2.0
V020 = pinned("0.2.0")  # the wrench from a 5-reading start, noise augmentation, no scale augmentation
V030 = pinned("0.3.0")  # + a per-sample wrench scale in training, no geometry features
# the encoder features with their first floor (0.1 mm, 1 mrad), as the lever rows were measured
FEATURES = pinned("0.3.0", encoder_features=["pose_increment", "pose_from_start"])
PAPER = (*ABSOLUTE, "--policy.decoder_input_noise=0.0")  # the paper's configuration (modeling_seq2seq)

VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        # the defaults (0.4.0: the 0.3.0 defaults + the exploration's geometry features, floor 0.5 mm)
        Variant("Seq2Seq", "seq2seq", (), "seq2seq_v040"),
        Variant("Seq2Seq-Oracle", "seq2seq_oracle", (), "seq2seq_oracle_v040"),
        Variant("Seq2Seq-LSTM", "seq2seq_lstm", (), "seq2seq_lstm_v040"),
        # the paper's configuration: its encoder tokens (o_t, a_t), the absolute wrench, no augmentation, no
        # decoder input noise (the skill-length head, the via-point standardisation and homing stay)
        Variant("Seq2Seq (paper)", "seq2seq", PAPER, "seq2seq_paper"),
        Variant("Seq2Seq-Oracle (paper)", "seq2seq_oracle", PAPER, "seq2seq_oracle_paper"),
        # the 0.3.0 defaults (the 0.2.0 defaults + a per-sample wrench scale in training)
        Variant("Seq2Seq (0.3.0 defaults)", "seq2seq", V030, "seq2seq_scale"),
        # the steps of the training config (configs/<task>_seq2seq.json), twice the experiments' 1,500
        Variant("Seq2Seq (0.3.0 defaults; 3000 steps)", "seq2seq", V030, "seq2seq_scale_3000", steps=3000),
        Variant("Seq2Seq-Oracle (0.3.0 defaults)", "seq2seq_oracle", V030, "seq2seq_oracle_scale"),
        Variant(
            "Seq2Seq-Oracle (every z_t; 0.3.0 defaults)",
            "seq2seq_oracle",
            (*V030, "--policy.oracle_all_steps=true"),
            "oracle_all_scale",
        ),
        Variant("Seq2Seq-LSTM (0.3.0 defaults)", "seq2seq_lstm", V030, "seq2seq_lstm_scale"),
        # issue 26's levers on the snap-on's precision, each alone against the 0.3.0 defaults
        Variant("Seq2Seq (latent 32)", "seq2seq", (*V030, "--policy.latent_dim=32"), "seq2seq_latent32"),
        Variant(
            "Seq2Seq (pose increments)",
            "seq2seq",
            pinned("0.3.0", encoder_features=["pose_increment"]),
            "seq2seq_pose_increment",
        ),
        Variant(
            "Seq2Seq (pose increments + from start)", "seq2seq", FEATURES, "seq2seq_pose_increment_start"
        ),
        # the features with a 5x floor on their per-step scale (robustness to gains and friction): the 0.4.0
        # defaults, trained before they were, with the same flags' values
        Variant(
            "Seq2Seq (pose increments + from start; floor 0.5 mm)",
            "seq2seq",
            pinned("0.4.0"),
            "seq2seq_pose_increment_start_floor",
        ),
        # lever 7: the 0.4.0 defaults at twice the steps (the warm-up and decay stretched with them)
        Variant(
            "Seq2Seq (0.4.0 defaults; 3000 steps)",
            "seq2seq",
            pinned("0.4.0"),
            "seq2seq_v040_3000",
            steps=3000,
        ),
        # lever 3: the planar symmetry augmentation, shifts up to 10 mm, turns up to 5 deg (0.087 rad), within
        # the limits the replay test holds for the snap-on (lerobot_seq2seq/symmetry.py)
        Variant(
            "Seq2Seq (0.4.0 defaults; planar augmentation)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.augment_planar=[0.01,0.01,0.087]"),
            "seq2seq_v040_planar",
        ),
        # lever 5: one Gaussian instead of a mixture of five (the mode can no longer jump between components)
        Variant(
            "Seq2Seq (0.4.0 defaults; 1 mixture component)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.n_components=1"),
            "seq2seq_v040_k1",
        ),
        Variant(
            "Seq2Seq (0.4.0 defaults; 10 mixture components)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.n_components=10"),
            "seq2seq_v040_k10",
        ),
        # lever 5's rest: a 5x lower floor on the mixture's standard deviations (0.05 -> 0.01 standardised
        # units, ~0.23 -> ~0.05 deg of yaw): can the components sharpen to the tolerance the skill needs?
        Variant(
            "Seq2Seq (0.4.0 defaults; min_std 0.01)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.min_std=0.01"),
            "seq2seq_v040_minstd001",
        ),
        # lever 7's rest, each alone: regularisation (dropout 0.1 -> 0.3, weight decay 1e-4 -> 0.05) and half
        # the learning rate (1e-3 -> 5e-4, the warm-up and cosine decay unchanged)
        Variant(
            "Seq2Seq (0.4.0 defaults; dropout 0.3)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.dropout=0.3"),
            "seq2seq_v040_dropout03",
        ),
        Variant(
            "Seq2Seq (0.4.0 defaults; weight decay 0.05)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.optimizer_weight_decay=0.05"),
            "seq2seq_v040_wd005",
        ),
        Variant(
            "Seq2Seq (0.4.0 defaults; lr 5e-4)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.optimizer_lr=0.0005"),
            "seq2seq_v040_lr5e4",
        ),
        # demonstrations recorded under every perturbation (`table.py --data-randomize realistic`): longer
        # episodes, as the door's "longer episodes" variant (start jitter lengthens the exploration)
        Variant(
            "Seq2Seq (0.4.0 defaults; longer episodes)",
            "seq2seq",
            (*pinned("0.4.0"), "--policy.max_exploration_steps=32", "--policy.max_skill_steps=48"),
            "seq2seq_v040_x32",
        ),
        # 20x the floor: 2 mm, 10 mrad (the robustness lever's next step)
        Variant(
            "Seq2Seq (pose increments + from start; floor 2 mm)",
            "seq2seq",
            pinned("0.4.0", encoder_feature_floor=[0.002, 0.01]),
            "seq2seq_pose_increment_start_floor2",
        ),
        Variant(
            "Seq2Seq-Oracle (pose increments + from start)",
            "seq2seq_oracle",
            FEATURES,
            "seq2seq_oracle_pose_increment_start",
        ),
        # lever 4: Eq. 7 on a 3-D linear head of a 16-D belief (Seq2Seq.estimate)
        Variant(
            "Seq2Seq-Oracle (latent 16 + 3-D head; pose increments + from start)",
            "seq2seq_oracle",
            (*FEATURES, "--policy.latent_dim=16"),
            "seq2seq_oracle_latent16_pose_increment_start",
        ),
        # lever 1: 10% of the demonstrations held out (the last 5 of 50), a checkpoint every steps / 6, the
        # one with the lowest held-out plan error kept (lerobot_seq2seq.selection)
        Variant(
            "Seq2Seq (pose increments + from start; selected)",
            "seq2seq",
            FEATURES,
            "seq2seq_pose_increment_start_selected",
            holdout=0.1,
        ),
        # the 0.2.0 defaults
        Variant("Seq2Seq (0.2.0 defaults)", "seq2seq", V020, "seq2seq_start5_noise"),
        Variant(
            "Seq2Seq (0.2.0 defaults; 3000 steps)", "seq2seq", V020, "seq2seq_start5_noise_3000", steps=3000
        ),
        Variant("Seq2Seq-Oracle (0.2.0 defaults)", "seq2seq_oracle", V020, "seq2seq_oracle_start5_noise"),
        # the same with the absolute wrench (the defaults before 0.2.0; Table I, the sweeps and the ablations
        # of docs/results.md were measured with these)
        Variant("Seq2Seq (absolute wrench)", "seq2seq", ABSOLUTE, "seq2seq"),
        Variant("Seq2Seq-Oracle (absolute wrench)", "seq2seq_oracle", ABSOLUTE, "seq2seq_oracle"),
        Variant(
            "Seq2Seq-Oracle (every z_t, absolute wrench)",
            "seq2seq_oracle",
            (*ABSOLUTE, "--policy.oracle_all_steps=true"),
            "oracle_all",
        ),
        Variant("Seq2Seq-LSTM (absolute wrench)", "seq2seq_lstm", ABSOLUTE, "seq2seq_lstm"),
        # BC-LSTM: its config has no learning-rate schedule; its own 3,000 steps (as docs/results.md had it)
        Variant("BC-LSTM", "bc_lstm", steps=3000, scheduler=False),
        # LeRobot's own policies on observation.state only (configs/<task>_{act,diffusion}.json): their step
        # counts give each at least Seq2Seq's wall-clock budget (docs/results.md)
        Variant("ACT (LeRobot)", "act", steps=1500, scheduler=False),
        Variant("Diffusion (LeRobot)", "diffusion", steps=1000, scheduler=False),
        # five times the steps (its cosine decay stretched with them): does it learn with more training?
        Variant(
            "Diffusion (LeRobot; 5000 steps)", "diffusion", (), "diffusion_5000", steps=5000, scheduler=False
        ),
        # the sensor-zero options measured on the way to the 0.2.0 defaults (issue: robustness)
        Variant(
            "Seq2Seq (wrench from start)", "seq2seq", sensor_zero(wrench_reference="start"), "seq2seq_start"
        ),
        # demonstrations recorded under randomization "start": up to 31 exploration and 42 skill steps
        Variant(
            "Seq2Seq (longer episodes)",
            "seq2seq",
            (*ABSOLUTE, "--policy.max_exploration_steps=32", "--policy.max_skill_steps=48"),
            "seq2seq_x32",
        ),
        Variant(
            "Seq2Seq (bias + noise augmentation)",
            "seq2seq",
            (*sensor_zero(augment_wrench_noise=[0.3, 0.01]), "--policy.augment_wrench_bias=[1.5,0.03]"),
            "seq2seq_augment",
        ),
        # the start reference cancels a bias exactly but makes the first reading's noise an offset of the
        # whole exploration; noise augmentation in training (applied before the reference) teaches that
        Variant(
            "Seq2Seq (wrench from start + noise augmentation)",
            "seq2seq",
            sensor_zero(wrench_reference="start", augment_wrench_noise=[0.3, 0.01]),
            "seq2seq_start_noise",
        ),
        # the start reference as the mean of the first 5 readings (before any touch): a bias still cancels
        # exactly, the readings' white noise leaves an offset sqrt(5) smaller than one reading's
        Variant(
            "Seq2Seq (wrench from a 5-reading start)",
            "seq2seq",
            sensor_zero(wrench_reference="start", wrench_reference_frames=5),
            "seq2seq_start5",
        ),
    )
}
TABLE_VARIANTS = ("Seq2Seq", "Seq2Seq-Oracle", "Seq2Seq-LSTM", "BC-LSTM")
LEROBOT_VARIANTS = ("ACT (LeRobot)", "Diffusion (LeRobot)")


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


def add_training_arguments(ap: Any) -> None:
    """The training and evaluation flags every experiment shares (argparse parser `ap`)."""
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--eval-episodes", type=int, default=200)
    ap.add_argument("--seeds", type=int, default=3, help="training seeds per variant (1000, 1001, 1002)")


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
        import shutil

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

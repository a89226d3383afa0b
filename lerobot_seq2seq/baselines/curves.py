"""Learning curves: success against interaction steps, as CSV (one row per evaluation) and a PNG."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path


@dataclass(frozen=True)
class CurvePoint:
    interaction_steps: int
    success_rate: float
    ci95_low: float
    ci95_high: float
    episodes: int
    wall_s: float  # training wall time when the evaluation started (s)


COLUMNS = [f.name for f in fields(CurvePoint)]


def append_point(path: str | Path, point: CurvePoint) -> None:
    """Add one row to the CSV at `path` (written with its header when new)."""
    path = Path(path)
    new = not path.is_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        if new:
            w.writeheader()
        w.writerow(asdict(point))


def read_curve(path: str | Path) -> list[CurvePoint]:
    with Path(path).open(newline="") as f:
        rows = list(csv.DictReader(f))
    missing = [c for c in COLUMNS if rows and c not in rows[0]]
    if missing:
        raise ValueError(f"{path}: columns {missing} missing, expected {COLUMNS}")
    return [
        CurvePoint(
            int(r["interaction_steps"]),
            float(r["success_rate"]),
            float(r["ci95_low"]),
            float(r["ci95_high"]),
            int(r["episodes"]),
            float(r["wall_s"]),
        )
        for r in rows
    ]


@dataclass(frozen=True)
class SeedMean:
    """Training seeds' curves of one method at the steps every seed reached: success rates (0-1)."""

    steps: list[int]
    mean: list[float]
    low: list[float]  # the lowest seed's rate
    high: list[float]  # the highest seed's
    seeds: int


def seed_mean(label: str, curves: Sequence[Sequence[CurvePoint]]) -> SeedMean:
    """The mean over training seeds at the interaction steps all `curves` share, and the seeds' range (the
    spread of training, not a sampling interval: each point is already a mean over episodes)."""
    shared = sorted(set.intersection(*({p.interaction_steps for p in c} for c in curves)))
    if not shared:
        lengths = ", ".join(
            f"{c[0].interaction_steps}-{c[-1].interaction_steps}" if c else "empty" for c in curves
        )
        raise ValueError(
            f"--curve {label!r}: its {len(curves)} curves (one per training seed) share no evaluation step "
            f"(steps {lengths}); give a label once per seed of the same schedule, or different labels"
        )
    rates = [{p.interaction_steps: p.success_rate for p in c} for c in curves]
    per_step = [[r[x] for r in rates] for x in shared]
    return SeedMean(
        shared, [sum(v) / len(v) for v in per_step], [min(v) for v in per_step], [max(v) for v in per_step],
        len(curves),
    )  # fmt: skip


def plot_curves(
    curves: Sequence[tuple[str, str | Path]], png: str | Path, title: str = "", logx: bool = False
) -> Path:
    """Success (%) against interaction steps, one line per label, from (label, csv) pairs; `logx` for
    curves whose steps differ by orders of magnitude (imitation from a few thousand steps, RL from hundreds
    of thousands). A label given once is one run with its 95% Wilson band shaded; a label given for several
    CSVs (one per training seed) is their mean (`seed_mean`) with the seeds' range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[list[CurvePoint]]] = {}
    for label, path in curves:
        groups.setdefault(label, []).append(read_curve(path))
    lines = [(label, runs) for label, runs in groups.items() if any(runs)]
    many = len(lines) > 6  # the legend beside the axes, not over the curves; 20 colours past 10 curves
    fig, ax = plt.subplots(figsize=(8.6 if many else 6.4, 4.0), dpi=120)
    cmap = plt.get_cmap("tab20" if len(lines) > 10 else "tab10")
    palette = [cmap(j) for j in range(cmap.N)]
    for i, (label, runs) in enumerate(lines):
        color = palette[i % len(palette)]
        if len(runs) == 1:
            pts = runs[0]
            x = [p.interaction_steps for p in pts]
            ax.plot(x, [100 * p.success_rate for p in pts], marker="o", ms=3, label=label, color=color)
            lo, hi = [100 * p.ci95_low for p in pts], [100 * p.ci95_high for p in pts]
        else:
            m = seed_mean(label, runs)
            x, name = m.steps, f"{label} (mean of {m.seeds} seeds, their range shaded)"
            ax.plot(x, [100 * v for v in m.mean], marker="o", ms=3, label=name, color=color)
            lo, hi = [100 * v for v in m.low], [100 * v for v in m.high]
        ax.fill_between(x, lo, hi, alpha=0.2, color=color)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel("interaction steps")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    if many:
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    else:
        ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    plt.close(fig)
    return png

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


def plot_curves(
    curves: Sequence[tuple[str, str | Path]], png: str | Path, title: str = "", logx: bool = False
) -> Path:
    """Success (%) against interaction steps, one line per (label, csv), the 95% Wilson band shaded; `logx`
    for curves whose steps differ by orders of magnitude (imitation from a few thousand steps, RL from
    hundreds of thousands)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    many = len(curves) > 6  # the legend beside the axes, not over the curves; 20 colours past 10 curves
    fig, ax = plt.subplots(figsize=(8.6 if many else 6.4, 4.0), dpi=120)
    cmap = plt.get_cmap("tab20" if len(curves) > 10 else "tab10")
    palette = [cmap(j) for j in range(cmap.N)]
    for i, (label, path) in enumerate(curves):
        pts = read_curve(path)
        if not pts:
            continue
        x = [p.interaction_steps for p in pts]
        color = palette[i % len(palette)]
        ax.plot(x, [100 * p.success_rate for p in pts], marker="o", ms=3, label=label, color=color)
        lo, hi = [100 * p.ci95_low for p in pts], [100 * p.ci95_high for p in pts]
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

"""Summary of a dataset: episodes, frames, exploration/skill lengths, success rate, hidden-state ranges,
episode context."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools import schema
from dataset_tools.reader import load_info, read_episodes


def summarize(root: str | Path) -> dict[str, Any]:
    root = Path(root)
    info = load_info(root)
    eps = read_episodes(root)
    side = schema.read_episode_sidecar(root)
    n_e = np.array([e.n_exploration for e in eps])
    n_s = np.array([e.n_skill for e in eps])
    lengths = np.array([len(e) for e in eps])

    def stats(a: np.ndarray) -> dict[str, float]:
        if a.size == 0:
            return {"min": 0, "mean": 0.0, "max": 0}
        return {"min": int(a.min()), "mean": float(a.mean()), "max": int(a.max())}

    hidden = [e.hidden_state for e in eps if e.hidden_state is not None]
    ranges = None
    if hidden:
        h = np.stack(hidden)  # (E, 3)
        ranges = {n: (float(h[:, j].min()), float(h[:, j].max())) for j, n in enumerate(schema.HIDDEN_NAMES)}
    ctx = info["features"].get(schema.CONTEXT)
    return {
        "root": str(root),
        "fps": info["fps"],
        "episodes": len(eps),
        "frames": int(lengths.sum()),
        "length": stats(lengths),
        "exploration": stats(n_e),
        "skill": stats(n_s),
        "success_rate": float(np.mean([e.success for e in eps])) if side else None,
        "hidden_state_ranges": ranges,
        "tasks": sorted({e.task for e in eps if e.task}),
        "features": sorted(info["features"]),
        "context_frames": None if ctx is None else schema.context_frames_of(ctx["shape"]),  # L, None: none
    }


def format_summary(s: dict[str, Any]) -> str:
    def row(name: str, st: dict[str, float]) -> str:
        return f"  {name:<12} min {st['min']:>5}  mean {st['mean']:>7.1f}  max {st['max']:>5}"

    succ = "unknown (no sidecar)" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
    lines = [
        f"dataset      {s['root']}",
        f"episodes     {s['episodes']}",
        f"frames       {s['frames']}  ({s['fps']} fps)",
        f"success rate {succ}",
        f"tasks        {', '.join(s['tasks'])}",
        "lengths (frames):",
        row("episode", s["length"]),
        row("exploration", s["exploration"]),
        row("skill", s["skill"]),
    ]
    if s["hidden_state_ranges"]:
        lines.append("hidden state ranges:")
        for n, (lo, hi) in s["hidden_state_ranges"].items():
            lines.append(f"  {n:<12} [{lo:+.4f}, {hi:+.4f}]")
    else:
        lines.append("hidden state  none")
    L = s["context_frames"]
    if L is None:
        lines.append(f"context      none (no {schema.CONTEXT}; `seq2seq-dataset add-context` adds it)")
    else:
        lines.append(
            f"context      {schema.CONTEXT}: L = {L} frames x {schema.CONTEXT_CHANNELS} channels "
            f"(longest episode {s['length']['max']})"
        )
    return "\n".join(lines)


def plot(root: str | Path, out: str | Path, max_episodes: int = 10) -> Path:
    """Episode lengths (exploration/skill), wrench norm over time, hidden-state scatter -> PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eps = read_episodes(root)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    idx = np.arange(len(eps))
    n_e = [e.n_exploration for e in eps]
    ax[0].bar(idx, n_e, label="exploration")
    ax[0].bar(idx, [e.n_skill for e in eps], bottom=n_e, label="skill")
    ax[0].set(xlabel="episode", ylabel="frames", title="episode lengths")
    ax[0].legend()
    for e in eps[:max_episodes]:
        f = np.linalg.norm(e.states[:, schema.WRENCH_SLICE][:, :3], axis=1)  # (T,)
        (line,) = ax[1].plot(f, lw=1)
        ax[1].axvline(e.n_exploration, color=line.get_color(), ls=":", lw=0.8)
    ax[1].set(xlabel="frame", ylabel="|f| (N)", title="force norm (dotted: skill starts)")
    hidden = [e.hidden_state for e in eps if e.hidden_state is not None]
    if hidden:
        h = np.stack(hidden)  # (E, 3)
        sc = ax[2].scatter(h[:, 0], h[:, 1], c=h[:, 2], cmap="viridis")
        fig.colorbar(sc, ax=ax[2], label="yaw (rad)")
        ax[2].set(xlabel="obj_x (m)", ylabel="obj_y (m)", title="hidden state")
    else:
        ax[2].set_title("no hidden-state labels")
        ax[2].axis("off")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out

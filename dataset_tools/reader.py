"""Read a LeRobot v3 dataset of this project back into `Episode`s (straight from its parquet files).

Letters: N = frames in the dataset, T = frames in an episode.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dataset_tools import schema
from dataset_tools.episode import Episode


def load_info(root: str | Path) -> dict[str, Any]:
    path = Path(root) / "meta" / "info.json"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} not found: {root} is not a LeRobot v3 dataset (expected meta/info.json)"
        )
    info: dict[str, Any] = json.loads(path.read_text())
    return info


def data_files(root: str | Path) -> list[Path]:
    return sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))


def load_frames(root: str | Path, with_file: bool = False) -> pd.DataFrame:
    """Every frame of the dataset, sorted by global index (`with_file`: plus a `_file` column)."""
    files = data_files(root)
    if not files:
        raise FileNotFoundError(f"{root}: no data/chunk-*/file-*.parquet files")
    parts = [pd.read_parquet(f) for f in files]
    if with_file:
        parts = [p.assign(_file=str(f)) for p, f in zip(parts, files, strict=True)]
    df = pd.concat(parts, ignore_index=True)
    return df.sort_values("index", kind="stable").reset_index(drop=True)


def stack(col: pd.Series, dim: int | None = None) -> np.ndarray:
    """A list/array-valued column as an (N, dim) float array; scalar columns as (N, 1)."""
    if len(col) == 0:
        return np.zeros((0, dim or 1), dtype=np.float32)
    first = col.iloc[0]
    if np.ndim(first) == 0:
        return col.to_numpy().reshape(-1, 1)
    return np.stack(col.to_numpy())


def read_episodes(root: str | Path, episodes: list[int] | None = None) -> list[Episode]:
    """The episodes of the dataset at `root` (all, or those listed, in that order), with sidecar facts."""
    root = Path(root)
    info = load_info(root)
    df = load_frames(root)
    tasks_path = root / "meta" / "tasks.parquet"
    task_of: dict[int, str] = {}
    if tasks_path.is_file():
        tdf = pd.read_parquet(tasks_path)
        task_of = {int(i): str(t) for t, i in zip(tdf.index, tdf["task_index"], strict=True)}
    side = {int(r["episode_index"]): r for r in schema.read_episode_sidecar(root)}
    has_hidden = schema.HIDDEN_STATE in info["features"]
    groups = {int(k): g for k, g in df.groupby("episode_index", sort=True)}
    wanted = list(groups) if episodes is None else episodes
    out: list[Episode] = []
    for i in wanted:
        g = groups[i].sort_values("frame_index")
        row = side.get(i, {})
        hidden = None
        if has_hidden:
            hidden = stack(g[schema.HIDDEN_STATE])[0].astype(np.float32)  # (3,)
        elif row.get("hidden_state") is not None:
            hidden = np.asarray(row["hidden_state"], dtype=np.float32)
        known = {
            "episode_index",
            "success",
            "seed",
            "hidden_state",
            "n_exploration",
            "n_skill",
            "length",
            "source",
        }
        out.append(
            Episode(
                states=stack(g[schema.OBS_STATE]).astype(np.float32),  # (T, 18)
                actions=stack(g[schema.ACTION]).astype(np.float32),  # (T, 6)
                phases=stack(g[schema.PHASE]).reshape(-1).astype(np.float32),  # (T,)
                hidden_state=hidden,
                success=bool(row.get("success", True)),
                seed=row.get("seed"),
                task=task_of.get(int(g["task_index"].iloc[0])),
                source=str(row.get("source", f"{root.name}#{i}")),
                extra={k: v for k, v in row.items() if k not in known},
            )
        )
    return out

"""A new dataset of N demonstrations of another, chosen by seed (sample-efficiency experiments)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dataset_tools import schema
from dataset_tools.errors import Problem, raise_if, where
from dataset_tools.reader import load_info, read_episodes
from dataset_tools.writer import check_target, write_episodes


def choose(n_available: int, n: int, seed: int) -> list[int]:
    """`n` distinct positions out of `n_available`, sorted: the first `n` of a permutation drawn by `seed`,
    so for one seed the subsets are nested (the 5 demonstrations are among the 10, the 10 among the 20)."""
    order = np.random.default_rng(seed).permutation(n_available)
    return sorted(int(i) for i in order[:n])


def subset(
    src: str | Path,
    root: str | Path,
    n: int,
    seed: int = 0,
    overwrite: bool = False,
    include_failed: bool = False,
    repo_id: str | None = None,
    context_frames: int | None = schema.CONTEXT_FRAMES,
) -> Path:
    """Write `n` episodes of `src`, drawn without replacement by `seed`, to `root`.

    Only successful episodes are candidates unless `include_failed`. Reproducible for (src, n, seed), and
    nested across n for one seed (see `choose`). The subset gets an L = `context_frames` episode context
    (None: none), whatever the source has.
    """
    src, root = Path(src), Path(root)
    check_target(root.absolute(), overwrite)
    load_info(src)
    eps_all = read_episodes(src)
    candidates = [i for i, e in zip(range(len(eps_all)), eps_all, strict=True) if include_failed or e.success]
    if not 0 < n <= len(candidates):
        raise_if(
            [
                Problem(
                    message=f"asked for {n} episodes, {src} has {len(candidates)} "
                    f"{'' if include_failed else 'successful '}episode(s): expected 1 <= N <= "
                    f"{len(candidates)}",
                    **where(src, "-", "-", "--n"),
                )
            ],
            "cannot subset",
        )
    chosen = [candidates[k] for k in choose(len(candidates), n, seed)]
    picked = []
    for i in chosen:
        e = eps_all[i]
        e.extra = {**e.extra, "source_episode_index": i}
        picked.append(e)
    src_info = {}
    if (src / schema.DATASET_SIDECAR).is_file():
        src_info = json.loads((src / schema.DATASET_SIDECAR).read_text())
    return write_episodes(
        root,
        picked,
        fps=int(load_info(src)["fps"]),
        task=picked[0].task or schema.DEFAULT_TASK,
        repo_id=repo_id or f"local/{root.name}",
        overwrite=overwrite,
        dataset_info={
            "created_by": "subset",
            "source": str(src),
            "n": n,
            "seed": seed,
            "source_episodes": chosen,
            "source_info": src_info,
        },
        context_frames=context_frames,
    )

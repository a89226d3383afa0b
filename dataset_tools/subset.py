"""A new dataset of N demonstrations of another, chosen by seed or the first N recorded (sample-efficiency
experiments; a DAgger dataset as it stood after N demonstrations)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dataset_tools import schema
from dataset_tools.episode import Episode
from dataset_tools.errors import Problem, raise_if, where
from dataset_tools.reader import iter_episodes, load_info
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
    first: bool = False,
) -> Path:
    """Write `n` episodes of `src`, drawn without replacement by `seed`, to `root` (streamed: one episode in
    memory at a time; the subset has no legacy `observation.context`, whatever the source has).

    Only successful episodes (the sidecar's `success`) are candidates unless `include_failed`. Reproducible
    for (src, n, seed), and nested across n for one seed (see `choose`). `first`: the first `n` candidates
    in recording order instead (`seed` unused): a dataset grown episode by episode, as `seq2seq-dagger`
    grows one, as it stood after its `n`-th episode.
    """
    src, root = Path(src), Path(root)
    check_target(root.absolute(), overwrite)
    info = load_info(src)
    side = {int(r["episode_index"]): r for r in schema.read_episode_sidecar(src)}
    total = int(info["total_episodes"])
    candidates = [i for i in range(total) if include_failed or bool(side.get(i, {}).get("success", True))]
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
    chosen = candidates[:n] if first else [candidates[k] for k in choose(len(candidates), n, seed)]

    def picked() -> Iterator[Episode]:
        for i, e in iter_episodes(src, chosen):
            e.extra = {**e.extra, "source_episode_index": i}
            yield e

    src_info = {}
    if (src / schema.DATASET_SIDECAR).is_file():
        src_info = json.loads((src / schema.DATASET_SIDECAR).read_text())
    return write_episodes(
        root,
        picked(),
        fps=int(info["fps"]),
        repo_id=repo_id or f"local/{root.name}",
        overwrite=overwrite,
        with_hidden_state=schema.HIDDEN_STATE in info["features"],
        robot_type=info.get("robot_type") or schema.ROBOT_TYPE,
        dataset_info={
            "created_by": "subset",
            "source": str(src),
            "n": n,
            "seed": None if first else seed,
            "first": first,
            "source_episodes": chosen,
            "source_info": src_info,
        },
    )

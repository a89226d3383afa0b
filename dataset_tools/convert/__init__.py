"""Convert a real-robot user's recordings (CSV / Parquet per episode, NPZ per episode, robomimic HDF5)
into this project's LeRobot dataset, through a YAML/JSON mapping file (see docs/dataset-format.md)."""

from __future__ import annotations

from pathlib import Path

from dataset_tools import schema
from dataset_tools.convert.build import episode_from_source
from dataset_tools.convert.mapping import Mapping, load_mapping, parse_mapping
from dataset_tools.convert.sources import SourceError, expand_inputs, iter_sources
from dataset_tools.episode import Episode
from dataset_tools.errors import Problem, raise_if, where
from dataset_tools.writer import check_target, hidden_state_problems, write_episodes

__all__ = ["Mapping", "convert", "load_episodes", "load_mapping", "parse_mapping"]


def load_episodes(inputs: list[str | Path], mapping: Mapping) -> list[Episode]:
    """Every episode of `inputs`, converted; one `DatasetInputError` listing every problem."""
    problems: list[Problem] = []
    episodes: list[Episode] = []
    files = expand_inputs(inputs, mapping)
    if not files:
        problems.append(
            Problem(
                message=f"no episode files found in {[str(i) for i in inputs]}, expected files "
                "with a known extension or an 'episodes:' glob",
                **where(",".join(map(str, inputs))),
            )
        )
    for path in files:
        n = 0
        try:
            for src in iter_sources(path, mapping):
                n += 1
                ep, probs = episode_from_source(src, mapping)
                problems += probs
                if ep is not None:
                    episodes.append(ep)
        except SourceError as e:
            problems.append(e.problem)
            continue
        if n == 0:
            problems.append(Problem(message="no episodes in file (empty data group)", **where(path)))
    problems += hidden_state_problems(episodes)
    raise_if(problems, "cannot convert")
    return episodes


def convert(
    inputs: list[str | Path],
    mapping: Mapping | str | Path,
    root: str | Path,
    overwrite: bool = False,
    repo_id: str | None = None,
    progress: bool = False,
    context_frames: int | None = schema.CONTEXT_FRAMES,
) -> Path:
    """Convert and write atomically to `root`; nothing is written if any episode has a problem (an episode
    longer than the L = `context_frames` episode context included; None: no context)."""
    m = mapping if isinstance(mapping, Mapping) else load_mapping(mapping)
    check_target(Path(root).absolute(), overwrite)
    eps = load_episodes(inputs, m)
    return write_episodes(
        root,
        eps,
        fps=m.fps,
        task=m.task,
        repo_id=repo_id or m.repo_id or f"local/{Path(root).name}",
        overwrite=overwrite,
        progress=progress,
        dataset_info={"created_by": "convert", "mapping": m.path, "inputs": [str(i) for i in inputs]},
        context_frames=context_frames,
    )

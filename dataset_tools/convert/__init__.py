"""Convert a real-robot user's recordings (CSV / Parquet per episode, NPZ per episode, robomimic HDF5, ROS 1
and ROS 2 bags, LeRobot datasets) into this project's LeRobot dataset, through a YAML/JSON mapping file
(see docs/dataset-format.md, "Converting recordings").

Episodes are converted and written one at a time into a staging folder (`writer.atomic_dir`), so memory is
bounded by one episode whatever their number; problems of every episode are collected on the way, and if
there is any the staging folder is discarded and one `DatasetInputError` lists them all.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

from dataset_tools import schema
from dataset_tools.convert.build import RATE_MISMATCH, episode_from_source, whole_rate
from dataset_tools.convert.mapping import Mapping, load_mapping, parse_mapping
from dataset_tools.convert.resample import Coverage
from dataset_tools.convert.sources import SourceError, expand_inputs, iter_sources
from dataset_tools.episode import Episode, episode_problems
from dataset_tools.errors import Problem, raise_if, where
from dataset_tools.writer import EpisodeWriter, atomic_dir, check_target

logger = logging.getLogger(__name__)
# What sits beside recordings in an input folder and is never one: listed as a note, not refused.
NOT_RECORDINGS = (".yaml", ".yml", ".json", ".md", ".txt", ".rst")

__all__ = ["Mapping", "convert", "iter_episodes", "load_episodes", "load_mapping", "parse_mapping"]


class Conversion:
    """Episodes of `inputs` converted one at a time; `problems` collects what is wrong with every one.

    `episodes()` yields only while no problem has been found (nothing after a problem would be kept), but
    goes on converting to the end so that every problem of every file is listed."""

    def __init__(self, inputs: list[str | Path], mapping: Mapping, skip_bad_inputs: bool = False) -> None:
        self.inputs, self.m, self.skip_bad_inputs = inputs, mapping, skip_bad_inputs
        self.problems: list[Problem] = []
        self.skipped: list[Problem] = []  # inputs not converted, with `skip_bad_inputs`
        self.count = 0

    def _bad_input(self, p: Problem) -> None:
        """An input that gives no episode: refused, or skipped (and said) with `skip_bad_inputs`."""
        if self.skip_bad_inputs:
            self.skipped.append(p)
            logger.warning("skipped %s", p)
        else:
            self.problems.append(
                Problem(
                    message=f"{p.message}; or convert the rest without this input (--skip-bad-inputs)",
                    **where(p.file, p.episode, p.row, p.field),
                )
            )

    def episodes(self) -> Iterator[Episode]:
        skipped: list[Problem] = []
        files = expand_inputs(self.inputs, self.m, skipped)
        for p in skipped:
            if Path(p.file).suffix.lower() in NOT_RECORDINGS:  # a README, a mapping: said, not refused
                logger.info("not converted: %s (%s)", p.file, "a text or configuration file")
            else:
                self._bad_input(p)
        if not files:
            self.problems.append(
                Problem(
                    message=f"no episode files found in {[str(i) for i in self.inputs]}, expected files "
                    "with a known extension, bags, LeRobot datasets or an 'episodes:' glob",
                    **where(",".join(map(str, self.inputs))),
                )
            )
        for path in files:
            n = 0
            try:
                for src in iter_sources(path, self.m):
                    n += 1
                    built = episode_from_source(src, self.m)
                    ep, probs = built.episode, built.problems
                    if built.rate is not None and not self.m.fps_given:
                        probs += self._take_rate(built.rate, src.file, src.name)
                    if built.reference is not None and self.m.reference_quaternion is None and not probs:
                        self.m = self.m.with_reference(
                            built.reference, f"the first pose of episode {src.name}"
                        )
                        logger.info(
                            "reference orientation R_ref (w, x, y, z) = [%s]: the first pose of episode %s",
                            ", ".join(f"{v:.6f}" for v in built.reference),
                            src.name,
                        )
                    if ep is not None:
                        probs += self._check(ep)
                    if ep is not None and built.coverage is not None:
                        self._report_coverage(ep, built.coverage, src.name)
                    if ep is not None and built.wrench_frame is not None:
                        ep.extra.update(built.wrench_frame)
                    self.problems += probs
                    self.count += 1
                    if ep is not None and not self.problems:
                        yield ep
            except SourceError as e:
                self._bad_input(e.problem)
                continue
            if n == 0:
                self._bad_input(Problem(message="no episodes in file (empty data group)", **where(path)))

    def _take_rate(self, rate: float, file: str, name: str) -> list[Problem]:
        """The first table with times and no `fps` sets the dataset's rate: its rows' measured rate."""
        fps = whole_rate(rate)
        if fps is None:
            return [
                Problem(
                    message=f"rows logged at {rate:.3f} Hz (1 / median interval of {self.m.timestamp!r}), "
                    f"not within {RATE_MISMATCH:.0%} of a whole number of frames per second, expected one "
                    "(a LeRobot dataset has an integer fps): resample the table with `--fps N`",
                    **where(file, name, "-", "timestamp"),
                )
            ]
        self.m = self.m.with_row_fps(fps, f"the rate measured from episode {name}, {rate:.3f} Hz")
        logger.info("fps %d: the rate of episode %s's rows (%.3f Hz, from its timestamps)", fps, name, rate)
        return []

    def _report_coverage(self, ep: Episode, cov: Coverage, name: str) -> None:
        """In the sidecar always; a note when more than one control period is dropped."""
        ep.extra.update({"dropped_head_s": round(cov.head, 6), "dropped_tail_s": round(cov.tail, 6)})
        if cov.head + cov.tail > 1.01 / self.m.fps:  # (1%: a stream's last sample on the last tick, rounded)
            logger.info("episode %s: %s (%.1f%% dropped)", name, cov.describe(), 100 * cov.share)

    def _check(self, ep: Episode) -> list[Problem]:
        """What the writer would refuse, as problems (the episode index is its place in the output)."""
        out = episode_problems(ep, self.count, ep.source)
        if self.m.hidden_state is not None and ep.hidden_state is None:
            out.append(
                Problem(
                    message="no hidden-state label", **where(ep.source, self.count, "-", schema.HIDDEN_STATE)
                )
            )
        return out

    def raise_if_problems(self) -> None:
        raise_if(self.problems, "cannot convert")


def iter_episodes(inputs: list[str | Path], mapping: Mapping, problems: list[Problem]) -> Iterator[Episode]:
    """Every converted episode of `inputs`, one at a time; every problem appended to `problems`."""
    c = Conversion(inputs, mapping)
    yield from c.episodes()
    problems += c.problems


def load_episodes(inputs: list[str | Path], mapping: Mapping) -> list[Episode]:
    """Every episode of `inputs` in a list (small inputs; `convert` streams them); one `DatasetInputError`
    listing every problem."""
    problems: list[Problem] = []
    eps = list(iter_episodes(inputs, mapping, problems))
    raise_if(problems, "cannot convert")
    return eps


def convert(
    inputs: list[str | Path],
    mapping: Mapping | str | Path,
    root: str | Path,
    overwrite: bool = False,
    repo_id: str | None = None,
    progress: bool = False,
    fps: int | None = None,
    max_trim: float | None = None,
    skip_bad_inputs: bool = False,
) -> Path:
    """Convert `inputs` and write them atomically to `root`, one episode at a time; nothing is written if
    any episode has a problem. `fps`: resample every stream onto an `fps` Hz control clock (overrides the
    mapping's `fps`); `max_trim`: the share of an episode the common clock may drop (overrides the mapping's
    `max_trim`); `skip_bad_inputs`: convert the rest when an input gives no episode (each one is logged
    and listed in meta/seq2seq_info.json), instead of refusing."""
    m = mapping if isinstance(mapping, Mapping) else load_mapping(mapping)
    m = m.with_fps(fps).with_max_trim(max_trim)
    if not m.fps_given:  # a LeRobot dataset keeps its own rate unless asked otherwise
        from dataset_tools.convert.lerobot_source import source_fps

        m = m.with_fps(source_fps(expand_inputs(inputs, m)))
    root = Path(root)
    check_target(root.absolute(), overwrite)
    repo = repo_id or m.repo_id or f"local/{root.name}"
    run = Conversion(inputs, m, skip_bad_inputs)
    with atomic_dir(root, overwrite) as staging:
        w = EpisodeWriter(
            staging,
            fps=m.fps,
            task=m.task,
            repo_id=repo,
            with_hidden_state=m.hidden_state is not None,
        )

        def fed() -> Iterator[Episode]:
            for ep in run.episodes():
                w.fps = run.m.fps  # a table's measured rate is known once its first episode is read
                yield ep

        episodes: Iterator[Episode] = fed()
        if progress:
            from tqdm import tqdm

            episodes = iter(tqdm(episodes, desc=f"converting into {root.name}", unit="ep"))
        try:
            w.add_many(episodes)
            if run.count == 0 and not run.problems:  # e.g. inputs with no episode in them
                run.problems.append(
                    Problem(message="no episodes to write, expected at least 1", **where(root))
                )
            run.raise_if_problems()  # inside atomic_dir: the staging folder is discarded
        except BaseException:
            w.abort()  # release LeRobot's open writers first, else they finalize into the removed folder
            raise
        w.close(
            {
                "created_by": "convert",
                "repo_id": repo,
                "mapping": m.path,
                "inputs": [str(i) for i in inputs],
                "fps": run.m.fps,
                "fps_from": run.m.fps_origin
                or ("the mapping, --fps or the input" if m.fps_given else "default"),
                "resampled": m.resample,
                "skipped_inputs": [f"{p.file}: {p.message}" for p in run.skipped],
                "reference_quaternion": run.m.reference_quaternion,
                "reference_from": run.m.reference_origin or "the mapping",
            }
        )
    return root

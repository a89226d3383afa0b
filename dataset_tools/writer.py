"""Write in-memory episodes into a LeRobot v3 dataset, atomically and fast.

The fast path hands LeRobot whole episodes (`save_episode(episode_data=...)`) instead of one `add_frame`
per step, so LeRobot's per-frame validation and list appends disappear; what LeRobot does per episode
(episode stats, metadata row, parquet row group, chunk/file rolling) is still its own code, so the files are
LeRobot's (a test checks them equal to an `add_frame` loop's). While writing, work that is a no-op for our
numeric features is skipped (`_skip_noop_work`, `_deferred_meta_json`, all undone on exit):
- `embed_images`, a per-row `datasets.map` that only matters for image columns (kept with images);
- `datasets.Dataset.from_dict`'s per-element encoding of each column: for plain numeric numpy columns the
  same arrow table is built directly with the features' arrow schema (anything else falls back);
- the content hash `datasets` computes to fingerprint each temporary per-episode `Dataset` (never cached);
- the per-frame `meta.get_task_index` pandas lookup (cached per dataset object; tasks only grow);
- rewriting meta/info.json and meta/stats.json after every episode of a batch: written once at its end;
- LeRobot's per-dimension histogram statistics of `observation.context` (~0.5 s per episode for its
  L * C = 2600 dimensions): the column is constant within an episode, so its statistics are LeRobot's own
  for one row (min = max = mean = quantiles = the context, std 0) with the episode's count
  (`_constant_context_stats`; equal to the histogram's up to its 1e-10 bin padding and float32 rounding).

Everything is built in a temporary folder beside the target and renamed into place when complete.

Letters: T = frames in an episode.
"""

from __future__ import annotations

import contextlib
import functools
import json
import shutil
import tempfile
import uuid
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools import schema
from dataset_tools.episode import Episode, as_episode, context_problems, episode_problems
from dataset_tools.errors import Problem, raise_if, where


class TargetExistsError(FileExistsError):
    pass


def check_target(root: Path, overwrite: bool) -> None:
    if root.exists() and not overwrite:
        raise TargetExistsError(
            f"{root} already exists; pass --overwrite (overwrite=True) to replace it, "
            "or choose another --root"
        )


@contextlib.contextmanager
def atomic_dir(root: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a not-yet-existing path beside `root`; on success it is renamed to `root`.

    On any exception (KeyboardInterrupt included) the temporary folder is removed and `root` is untouched.
    An existing `root` raises `TargetExistsError` unless `overwrite`.
    """
    root = Path(root).absolute()
    check_target(root, overwrite)
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.tmp-", dir=root.parent))
    try:
        yield staging / "dataset"
        check_target(root, overwrite)
        old = None
        if root.exists():
            old = root.parent / f".{root.name}.old-{uuid.uuid4().hex[:8]}"
            root.rename(old)
        (staging / "dataset").rename(root)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def _skip_noop_work(features: dict[str, dict[str, Any]]) -> Iterator[None]:
    """Skip `embed_images` (no images) and per-episode content fingerprints while LeRobot writes."""
    import datasets.arrow_dataset as arrow_dataset
    import lerobot.datasets.dataset_writer as dataset_writer

    has_images = any(ft["dtype"] in ("image", "video") for ft in features.values())
    saved = (dataset_writer.embed_images, arrow_dataset.generate_fingerprint, arrow_dataset.Dataset.from_dict)
    original_from_dict = arrow_dataset.Dataset.from_dict

    def from_dict(mapping: dict[str, Any], features: Any = None, info: Any = None, split: Any = None) -> Any:
        table = _arrow_table(mapping, features) if info is None else None
        if table is None:  # anything but plain numeric numpy columns: datasets' own (per-element) path
            return original_from_dict(mapping, features=features, info=info, split=split)
        from datasets.info import DatasetInfo
        from datasets.table import InMemoryTable

        return arrow_dataset.Dataset(InMemoryTable(table), info=DatasetInfo(features=features), split=split)

    if not has_images:
        dataset_writer.embed_images = lambda ds: ds
        arrow_dataset.Dataset.from_dict = from_dict
    arrow_dataset.generate_fingerprint = lambda ds: uuid.uuid4().hex
    try:
        yield
    finally:
        dataset_writer.embed_images, arrow_dataset.generate_fingerprint = saved[:2]
        arrow_dataset.Dataset.from_dict = saved[2]


def _arrow_table(mapping: dict[str, Any], features: Any) -> Any:
    """The arrow table `datasets` would build for numeric numpy columns, without its per-element encoding;
    None if a column is anything else (then the caller falls back to `datasets`)."""
    import pyarrow as pa

    if features is None:
        return None
    schema_ = features.arrow_schema
    columns = []
    for field in schema_:
        a = mapping.get(field.name)
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf":
            return None
        t = field.type
        if pa.types.is_fixed_size_list(t) and a.ndim == 2 and a.shape[1] == t.list_size:
            if not (pa.types.is_integer(t.value_type) or pa.types.is_floating(t.value_type)):
                return None
            flat = pa.array(np.ascontiguousarray(a).reshape(-1), type=t.value_type)
            columns.append(pa.FixedSizeListArray.from_arrays(flat, t.list_size))
        elif (pa.types.is_integer(t) or pa.types.is_floating(t)) and a.ndim == 1:
            columns.append(pa.array(a, type=t))
        else:
            return None
    return pa.Table.from_arrays(columns, schema=schema_)


@contextlib.contextmanager
def _constant_context_stats() -> Iterator[None]:
    """Per-episode statistics of `observation.context` in closed form (the module docstring says why)."""
    import lerobot.datasets.compute_stats as compute_stats
    import lerobot.datasets.dataset_writer as dataset_writer

    original = dataset_writer.compute_episode_stats

    def compute(
        episode_data: dict[str, Any], features: dict, quantile_list: list[float] | None = None
    ) -> dict:
        ctx = episode_data.get(schema.CONTEXT)
        if not isinstance(ctx, np.ndarray) or ctx.ndim != 2 or len(ctx) < 1 or not (ctx == ctx[:1]).all():
            return original(episode_data, features, quantile_list)  # not one constant row: LeRobot's way
        stats = original(
            {k: v for k, v in episode_data.items() if k != schema.CONTEXT}, features, quantile_list
        )
        one = compute_stats.get_feature_stats(ctx[:1], axis=0, keepdims=False, quantile_list=quantile_list)
        one["count"] = np.array([len(ctx)])
        stats[schema.CONTEXT] = one
        return {k: stats[k] for k in episode_data if k in stats}  # LeRobot's key order (metadata columns)

    dataset_writer.compute_episode_stats = compute
    try:
        yield
    finally:
        dataset_writer.compute_episode_stats = original


@contextlib.contextmanager
def _deferred_meta_json(writer: EpisodeWriter) -> Iterator[None]:
    """LeRobot rewrites meta/info.json and meta/stats.json after every episode; write them once at the end.

    The in-memory `meta.info` / `meta.stats` are updated as usual; only the file writes are deferred."""
    import lerobot.datasets.dataset_metadata as dataset_metadata

    saved = (dataset_metadata.write_info, dataset_metadata.write_stats)
    dataset_metadata.write_info = lambda info, root: None
    dataset_metadata.write_stats = lambda stats, root: None
    try:
        yield
    finally:
        dataset_metadata.write_info, dataset_metadata.write_stats = saved
        ds = writer._ds
        if ds is not None and ds.meta.total_episodes > 0:
            saved[0](ds.meta.info, ds.meta.root)
            if ds.meta.stats is not None:
                saved[1](ds.meta.stats, ds.meta.root)


def episode_buffer(
    ep: Episode,
    episode_index: int,
    fps: int,
    task: str,
    with_hidden: bool,
    context_frames: int | None = None,
) -> dict[str, Any]:
    """The dict `DatasetWriter.save_episode(episode_data=...)` takes, equal to what T `add_frame`s build.

    `context_frames` L: also the `observation.context` column (the episode's `schema.episode_context`,
    the same on all T frames); None: no context column."""
    T = len(ep)
    buf: dict[str, Any] = {
        "size": T,
        "task": [task] * T,
        "episode_index": episode_index,
        "frame_index": np.arange(T, dtype=np.int64),  # (T,)
        "timestamp": np.arange(T) / fps,  # (T,) float64 like add_frame (stats are computed before the cast)
        "index": None,  # filled by save_episode
        "task_index": None,  # filled by save_episode
        schema.OBS_STATE: np.ascontiguousarray(ep.states, dtype=np.float32),  # (T, 18)
        schema.ACTION: np.ascontiguousarray(ep.actions, dtype=np.float32),  # (T, 6)
        schema.PHASE: np.asarray(ep.phases, dtype=np.float32).reshape(T, 1),  # (T, 1)
    }
    if with_hidden:
        assert ep.hidden_state is not None
        h = np.asarray(ep.hidden_state, dtype=np.float32).reshape(1, schema.HIDDEN_DIM)  # (1, 3)
        buf[schema.HIDDEN_STATE] = np.repeat(h, T, axis=0)  # (T, 3)
    if context_frames is not None:
        ctx = schema.episode_context(
            buf[schema.OBS_STATE], buf[schema.ACTION], buf[schema.PHASE], context_frames
        )
        buf[schema.CONTEXT] = np.broadcast_to(ctx, (T, ctx.shape[0]))  # (T, L * C), a read-only view
    return buf


def dataset_context_frames(root: str | Path) -> int | None:
    """L of the `observation.context` of the dataset at `root` (None: it has none)."""
    info = json.loads((Path(root) / "meta" / "info.json").read_text())
    ft = info["features"].get(schema.CONTEXT)
    return None if ft is None else schema.context_frames_of(ft["shape"])


def sidecar_row(ep: Episode, episode_index: int) -> dict[str, Any]:
    row: dict[str, Any] = {
        "episode_index": episode_index,
        "success": bool(ep.success),
        "seed": ep.seed,
        "hidden_state": None if ep.hidden_state is None else [float(v) for v in ep.hidden_state],
        "n_exploration": ep.n_exploration,
        "n_skill": ep.n_skill,
        "length": len(ep),
        "source": ep.source,
    }
    row.update(ep.extra)
    return row


def write_sidecars(root: Path, rows: Sequence[dict[str, Any]], dataset_info: dict[str, Any]) -> None:
    (root / schema.EPISODES_SIDECAR).parent.mkdir(parents=True, exist_ok=True)
    with open(root / schema.EPISODES_SIDECAR, "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    info = {"format_version": schema.FORMAT_VERSION, **dataset_info}
    (root / schema.DATASET_SIDECAR).write_text(json.dumps(info, indent=2) + "\n")


def hidden_state_problems(episodes: Sequence[Episode], file: str = "-") -> list[Problem]:
    have = [ep.hidden_state is not None for ep in episodes]
    if any(have) and not all(have):
        missing = [str(i) for i, h in enumerate(have) if not h][:10]
        return [
            Problem(
                message="hidden-state labels present in some episodes but absent in "
                f"episode(s) {', '.join(missing)}: give one for every episode or for none",
                **where(file, ",".join(missing), "-", schema.HIDDEN_STATE),
            )
        ]
    return []


class EpisodeWriter:
    """Append episodes to a LeRobot dataset with the fast path; `checkpoint()` makes it loadable.

    LeRobot's parquet files are only readable after `finalize()`, so `checkpoint()` finalizes and the next
    `add` resumes (a new data file per segment). Use `write_episodes` for a one-shot atomic write.
    `context_frames`: L of the `observation.context` column (None: none) of a new dataset; appending to an
    existing one keeps that dataset's (`self.context_frames`).
    """

    def __init__(
        self,
        root: str | Path,
        fps: int = schema.DEFAULT_FPS,
        task: str = schema.DEFAULT_TASK,
        repo_id: str = "local/seq2seq",
        with_hidden_state: bool = True,
        robot_type: str = schema.ROBOT_TYPE,
        extra_features: dict[str, dict[str, Any]] | None = None,
        use_videos: bool = False,
        context_frames: int | None = schema.CONTEXT_FRAMES,
    ) -> None:
        self.root = Path(root)
        self.fps = fps
        self.task = task
        self.repo_id = repo_id
        self.with_hidden = with_hidden_state
        self.robot_type = robot_type
        if (self.root / "meta" / "info.json").is_file():
            context_frames = dataset_context_frames(self.root)
        self.context_frames = context_frames
        raise_if(context_problems([], context_frames), f"cannot write {self.root}")
        self.features = {**schema.features(with_hidden_state, context_frames), **(extra_features or {})}
        self.use_videos = use_videos
        self._ds: Any = None
        self.rows: list[dict[str, Any]] = []
        if self.root.exists():
            self.rows = schema.read_episode_sidecar(self.root)

    @property
    def num_episodes(self) -> int:
        return len(self.rows)

    def _open(self) -> Any:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        if self._ds is None:
            if (self.root / "meta" / "info.json").exists():
                self._ds = LeRobotDataset.resume(self.repo_id, root=self.root, video_backend="pyav")
            else:
                if self.root.exists():  # e.g. an empty folder left by a failed create
                    shutil.rmtree(self.root)
                self._ds = LeRobotDataset.create(
                    self.repo_id,
                    self.fps,
                    self.features,
                    root=self.root,
                    robot_type=self.robot_type,
                    use_videos=self.use_videos,
                    video_backend="pyav",
                )
            # save_episode looks the task up once per frame (a pandas .loc each); tasks are only ever added
            # before the lookup, so caching it per dataset object is exact.
            self._ds.meta.get_task_index = functools.lru_cache(maxsize=None)(self._ds.meta.get_task_index)
        return self._ds

    def add(self, ep: Any, frames: dict[str, np.ndarray] | None = None) -> int:
        """Save one episode; `frames` maps extra (e.g. image) feature keys to (T, ...) arrays."""
        e = as_episode(ep)
        idx = self.num_episodes
        raise_if(
            episode_problems(e, idx) + context_problems([e], self.context_frames, idx), "invalid episode"
        )
        if self.with_hidden and e.hidden_state is None:
            raise_if(
                [
                    Problem(
                        message="no hidden-state label, but this dataset has them",
                        **where(e.source, idx, "-", schema.HIDDEN_STATE),
                    )
                ]
            )
        ds = self._open()
        buf = episode_buffer(
            e, ds.meta.total_episodes, self.fps, e.task or self.task, self.with_hidden, self.context_frames
        )
        buf = {k: buf[k] for k in ("size", "task", *ds.meta.features) if k in buf}  # add_frame's key order
        if frames:
            ours = schema.features(self.with_hidden, self.context_frames)
            for t in range(len(e)):  # images go through LeRobot's per-frame image writer
                frame = {k: v[t] for k, v in buf.items() if k in ours}
                frame.update({k: v[t] for k, v in frames.items()})
                frame["task"] = buf["task"][t]
                ds.add_frame(frame)
            with _constant_context_stats():
                ds.save_episode()
        else:
            with _skip_noop_work(self.features), _constant_context_stats():
                ds.save_episode(episode_data=buf)
        self.rows.append(sidecar_row(e, idx))
        return idx

    def add_many(self, episodes: Iterable[Any]) -> None:
        """`add` each (no video frames), writing LeRobot's info/stats JSON once instead of per episode."""
        with _deferred_meta_json(self):
            for ep in episodes:
                self.add(ep)

    def checkpoint(self, dataset_info: dict[str, Any] | None = None) -> None:
        """Finalize what is saved so far (loadable by LeRobotDataset) and write the sidecars."""
        if self._ds is not None:
            self._ds.finalize()
            self._ds = None
        if self.root.exists():
            write_sidecars(self.root, self.rows, dataset_info or {})

    close = checkpoint

    def abort(self) -> None:
        """Release LeRobot's writers without caring about the files (they are about to be deleted); else
        their `__del__` would finalize later and write into a folder that is gone."""
        if self._ds is not None:
            with contextlib.suppress(Exception):
                self._ds.finalize()
            self._ds = None


def write_episodes(
    root: str | Path,
    episodes: Iterable[Any],
    fps: int = schema.DEFAULT_FPS,
    task: str = schema.DEFAULT_TASK,
    repo_id: str = "local/seq2seq",
    overwrite: bool = False,
    with_hidden_state: bool | None = None,
    robot_type: str = schema.ROBOT_TYPE,
    dataset_info: dict[str, Any] | None = None,
    progress: bool = False,
    context_frames: int | None = schema.CONTEXT_FRAMES,
) -> Path:
    """Write `episodes` (Episode, dict or EpisodeRecord-like objects) as a complete LeRobot v3 dataset.

    Every episode is checked first (one `DatasetInputError` listing every problem, nothing written). The
    dataset is built in a temporary folder beside `root` and renamed to `root` when complete; an existing
    `root` raises `TargetExistsError` unless `overwrite`. `with_hidden_state=None`: store the
    `observation.hidden_state` feature iff every episode has a label. `context_frames` L: store the
    `observation.context` feature with room for L frames (every episode must fit); None: no context.
    Returns `root`.
    """
    root = Path(root)
    check_target(root.absolute(), overwrite)
    eps = [as_episode(e) for e in episodes]
    problems: list[Problem] = []
    if not eps:
        problems.append(Problem(message="no episodes to write, expected at least 1", **where(root)))
    for i, e in enumerate(eps):
        problems += episode_problems(e, i)
    problems += hidden_state_problems(eps)
    problems += context_problems(eps, context_frames)
    if with_hidden_state is None:
        with_hidden_state = bool(eps) and all(e.hidden_state is not None for e in eps)
    elif with_hidden_state:
        problems += [
            Problem(
                message="no hidden-state label, but with_hidden_state=True",
                **where(e.source, i, "-", schema.HIDDEN_STATE),
            )
            for i, e in enumerate(eps)
            if e.hidden_state is None
        ]
    raise_if(problems, f"cannot write {root}")

    with atomic_dir(root, overwrite) as tmp:
        w = EpisodeWriter(
            tmp,
            fps=fps,
            task=task,
            repo_id=repo_id,
            with_hidden_state=with_hidden_state,
            robot_type=robot_type,
            context_frames=context_frames,
        )
        it: Iterable[Episode] = eps
        if progress:
            from tqdm import tqdm

            it = tqdm(eps, desc=f"writing {root.name}", unit="ep")
        try:
            w.add_many(it)
        except BaseException:
            w.abort()
            raise
        w.checkpoint({"created_by": "write_episodes", "repo_id": repo_id, **(dataset_info or {})})
    return root

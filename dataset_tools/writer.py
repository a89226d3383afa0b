"""Write episodes into a LeRobot v3 dataset through LeRobot's public API: streamed, atomic, resumable.

Every episode goes to LeRobot whole, `LeRobotDataset.save_episode(episode_data=...)`, with the buffer that
T `add_frame`s would build (`episode_buffer`; a test checks the files equal an `add_frame` loop's): LeRobot
computes the statistics, writes the parquet row group and the episode metadata and rolls the files itself.
Nothing inside lerobot or datasets is replaced, so a LeRobot release that keeps `create` / `resume` /
`save_episode` / `finalize` is a version bump here.

Speed: about that of the `add_frame` loop (bench/bench_dataset.py), because LeRobot 0.6.1's cost is inside
`save_episode`, per frame, whatever the caller does. Measured for a 66-frame episode without images
(~80 ms in all; docs/benchmarks.md, "Dataset tools"), what upstream would need to change to go ~5x faster:
- `DatasetWriter._save_episode_data` (lerobot/datasets/dataset_writer.py:447, unchanged on main) calls
  `embed_images(ep_dataset)` whatever the features: a per-row `datasets.map(embed_table_storage)`
  (lerobot/datasets/io_utils.py:116) that is a no-op without image features, 54 ms (0.8 ms per frame);
- the line before, `datasets.Dataset.from_dict(ep_dict, features=...)` encodes the numpy columns element by
  element (10.7 ms) where `pyarrow` takes them as they are;
- smaller: `compute_episode_stats` (8.5 ms, needed), one `meta.get_task_index` pandas lookup per frame
  (dataset_writer.py:294, 2.2 ms) and `write_info` + `write_stats` after every episode
  (dataset_metadata.py:678-681, 2.4 ms).

Streaming: `write_episodes` takes any iterable and holds one episode at a time. Resumable: `EpisodeWriter`
appends to a dataset across processes; `checkpoint()` finalizes (LeRobot's parquet files are unreadable
before `finalize`) and records what is on disk in `meta/seq2seq_checkpoint.json`; a writer killed between
checkpoints leaves unfinished files and counters behind, which the next `EpisodeWriter` on that folder rolls
back to the last checkpoint (`restore_checkpoint`), so every checkpointed episode stays loadable.

Letters: T = frames in an episode.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
import uuid
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools import schema
from dataset_tools.episode import Episode, as_episode, episode_problems
from dataset_tools.errors import Problem, raise_if, where

CHECKPOINT_FILE = "meta/seq2seq_checkpoint.json"
# What LeRobot appends to while writing (new files after every `resume`); the rest of meta/ is rewritten.
_APPENDED_DIRS = ("data", "meta/episodes", "videos")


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


def episode_buffer(ep: Episode, episode_index: int, fps: int, task: str, with_hidden: bool) -> dict[str, Any]:
    """The dict `LeRobotDataset.save_episode(episode_data=...)` takes, equal to what T `add_frame`s build."""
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
    return buf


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


def write_text_atomic(path: Path, text: str) -> None:
    """Replace `path` atomically (a kill leaves the old or the new file, never half of one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def write_sidecars(root: Path, rows: Sequence[dict[str, Any]], dataset_info: dict[str, Any]) -> None:
    write_text_atomic(root / schema.EPISODES_SIDECAR, "".join(json.dumps(r) + "\n" for r in rows))
    info = {"format_version": schema.FORMAT_VERSION, **dataset_info}
    write_text_atomic(root / schema.DATASET_SIDECAR, json.dumps(info, indent=2) + "\n")


def _label_mix_problems(labelled: list[int], unlabelled: list[int], file: str = "-") -> list[Problem]:
    if not (labelled and unlabelled):
        return []
    missing = [str(i) for i in unlabelled[:10]]
    return [
        Problem(
            message="hidden-state labels present in some episodes but absent in "
            f"episode(s) {', '.join(missing)}: give one for every episode or for none",
            **where(file, ",".join(missing), "-", schema.HIDDEN_STATE),
        )
    ]


def _appended_files(root: Path) -> list[str]:
    return sorted(
        str(f.relative_to(root)) for d in _APPENDED_DIRS if (root / d).is_dir() for f in (root / d).rglob("*")
        if f.is_file()
    )  # fmt: skip


def _checkpoint_state(root: Path) -> dict[str, Any]:
    """What a checkpoint records: LeRobot's appended files and the metadata it rewrites after each episode."""
    import pandas as pd

    tasks_path = root / "meta" / "tasks.parquet"
    tasks: dict[str, int] = {}
    if tasks_path.is_file():
        df = pd.read_parquet(tasks_path)
        tasks = {str(t): int(i) for t, i in zip(df.index, df["task_index"], strict=True)}
    stats = root / "meta" / "stats.json"
    return {
        "files": _appended_files(root),
        "info_json": (root / "meta" / "info.json").read_text(),
        "stats_json": stats.read_text() if stats.is_file() else None,
        "tasks": tasks,
    }


def restore_checkpoint(root: str | Path) -> bool:
    """Roll the dataset at `root` back to its last `EpisodeWriter.checkpoint()` (if it has one): remove the
    files LeRobot appended since, put back the info.json, stats.json and tasks it rewrote, and drop the
    episode sidecar rows of the episodes that went. True if anything had to be undone (a writer was killed
    or interrupted between checkpoints)."""
    root = Path(root)
    path = root / CHECKPOINT_FILE
    if not path.is_file():
        return False
    saved = json.loads(path.read_text())
    now = _checkpoint_state(root)
    if all(now[k] == saved[k] for k in now):
        return False
    keep = set(saved["files"])
    for rel in now["files"]:
        if rel not in keep:
            (root / rel).unlink()
    write_text_atomic(root / "meta" / "info.json", saved["info_json"])
    if saved["stats_json"] is not None:
        write_text_atomic(root / "meta" / "stats.json", saved["stats_json"])
    if saved["tasks"] != now["tasks"]:
        import pandas as pd
        from lerobot.datasets.io_utils import write_tasks

        tasks = saved["tasks"]
        index = pd.Index(list(tasks), name="task")
        write_tasks(pd.DataFrame({"task_index": list(tasks.values())}, index=index), root)
    n = int(json.loads(saved["info_json"])["total_episodes"])
    rows = [r for r in schema.read_episode_sidecar(root) if int(r["episode_index"]) < n]
    write_text_atomic(root / schema.EPISODES_SIDECAR, "".join(json.dumps(r) + "\n" for r in rows))
    return True


def checkpoint_extra(root: str | Path) -> dict[str, Any]:
    """What the caller saved with the last checkpoint of the dataset at `root` ({} if it has none)."""
    path = Path(root) / CHECKPOINT_FILE
    if not path.is_file():
        return {}
    saved: dict[str, Any] = json.loads(path.read_text())
    return saved.get("extra", {})


def legacy_context_frames(root: str | Path) -> int | None:
    """L of the legacy `observation.context` column of the dataset at `root` (None: it has none)."""
    info = json.loads((Path(root) / "meta" / "info.json").read_text())
    ft = info["features"].get(schema.CONTEXT)
    return None if ft is None else schema.context_frames_of(ft["shape"])


class EpisodeWriter:
    """Append episodes to a new or existing LeRobot dataset at `root`, one at a time.

    `checkpoint()` makes what is saved so far loadable (LeRobot `finalize`, sidecars, the checkpoint record);
    the next `add` resumes (LeRobot starts new data files after a resume, so checkpoint every many episodes,
    not after each). `close()` is the last checkpoint of a finished dataset. Opening an existing folder rolls
    back whatever a killed writer left after its last checkpoint. An existing dataset keeps its own
    features (hidden-state label or not); one with the legacy `observation.context` column is refused.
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
    ) -> None:
        self.root = Path(root)
        self.fps = fps
        self.task = task
        self.repo_id = repo_id
        self.with_hidden = with_hidden_state
        self.robot_type = robot_type
        self.use_videos = use_videos
        self.features = {**schema.features(with_hidden_state), **(extra_features or {})}
        self._ds: Any = None
        self.rows: list[dict[str, Any]] = []
        if (self.root / "meta" / "info.json").is_file():
            restore_checkpoint(self.root)
            L = legacy_context_frames(self.root)
            if L is not None:
                raise_if(
                    [
                        Problem(
                            message=f"the dataset has the legacy per-frame episode copy ({L} frames), which "
                            "is no longer written: expected a dataset without it; copy it without the "
                            f"column first (`seq2seq-dataset strip-context {self.root} --root DST`)",
                            **where(self.root / "meta" / "info.json", "-", "-", schema.CONTEXT),
                        )
                    ],
                    f"cannot append to {self.root}",
                )
            info = json.loads((self.root / "meta" / "info.json").read_text())
            self.with_hidden = schema.HIDDEN_STATE in info["features"]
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
        return self._ds

    def add(self, ep: Any, frames: dict[str, np.ndarray] | None = None) -> int:
        """Save one episode (checked first: one `DatasetInputError` listing its problems); `frames` maps extra
        (e.g. video) feature keys to (T, ...) arrays. Returns its episode index."""
        e = as_episode(ep)
        idx = self.num_episodes
        problems = episode_problems(e, idx)
        if self.with_hidden and e.hidden_state is None:
            problems.append(
                Problem(
                    message="no hidden-state label, but this dataset has them: expected (3,) "
                    "(obj_x, obj_y, obj_yaw) for every episode",
                    **where(e.source, idx, "-", schema.HIDDEN_STATE),
                )
            )
        raise_if(problems, "invalid episode")
        ds = self._open()
        buf = episode_buffer(e, ds.meta.total_episodes, self.fps, e.task or self.task, self.with_hidden)
        buf = {k: buf[k] for k in ("size", "task", *ds.meta.features) if k in buf}  # add_frame's key order
        if frames:
            ours = schema.features(self.with_hidden)
            for t in range(len(e)):  # images and videos go through LeRobot's per-frame image writer
                frame = {k: v[t] for k, v in buf.items() if k in ours}
                frame.update({k: v[t] for k, v in frames.items()})
                frame["task"] = buf["task"][t]
                ds.add_frame(frame)
            ds.save_episode()
        else:
            ds.save_episode(episode_data=buf)
        self.rows.append(sidecar_row(e, idx))
        return idx

    def add_many(self, episodes: Iterable[Any]) -> None:
        for ep in episodes:
            self.add(ep)

    def _finalize(self) -> None:
        if self._ds is not None:
            self._ds.finalize()
            self._ds = None

    def checkpoint(
        self, dataset_info: dict[str, Any] | None = None, extra: dict[str, Any] | None = None
    ) -> None:
        """Finalize what is saved so far (loadable by `LeRobotDataset`), write the sidecars and record the
        checkpoint (with `extra`, e.g. a recorder's own state, written in the same file: one atomic step)."""
        self._finalize()
        if not self.root.exists():
            return
        write_sidecars(self.root, self.rows, dataset_info or {})
        record = {**_checkpoint_state(self.root), "extra": extra or {}}
        write_text_atomic(self.root / CHECKPOINT_FILE, json.dumps(record))

    def close(self, dataset_info: dict[str, Any] | None = None) -> None:
        """The last checkpoint of a finished dataset: finalize, write the sidecars, no checkpoint record."""
        self._finalize()
        if not self.root.exists():
            return
        write_sidecars(self.root, self.rows, dataset_info or {})
        (self.root / CHECKPOINT_FILE).unlink(missing_ok=True)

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
) -> Path:
    """Write `episodes` (Episode, dict or EpisodeRecord-like objects, any iterable: one is held at a time)
    as a complete LeRobot v3 dataset at `root`. Returns `root`.

    Every episode is checked; after the first problem nothing more is written but checking goes on, and one
    `DatasetInputError` lists every problem of every episode, with nothing left behind. The dataset is built
    in a temporary folder beside `root` and renamed to `root` when complete; an existing `root` raises
    `TargetExistsError` unless `overwrite`. `with_hidden_state=None`: store the `observation.hidden_state`
    feature iff the episodes have a label (all or none of them must). No per-frame episode copy is written
    (the policy reads whole episodes into its episode table).
    """
    root = Path(root)
    check_target(root.absolute(), overwrite)
    problems: list[Problem] = []
    labelled: list[int] = []
    unlabelled: list[int] = []
    n = 0
    it: Iterable[Any] = episodes
    if progress:
        from tqdm import tqdm

        it = tqdm(episodes, desc=f"writing {root.name}", unit="ep")
    with atomic_dir(root, overwrite) as tmp:
        writer: EpisodeWriter | None = None
        try:
            for i, obj in enumerate(it):
                e = as_episode(obj)
                n += 1
                (labelled if e.hidden_state is not None else unlabelled).append(i)
                probs = episode_problems(e, i)
                if with_hidden_state and e.hidden_state is None:
                    probs.append(
                        Problem(
                            message="no hidden-state label, but with_hidden_state=True",
                            **where(e.source, i, "-", schema.HIDDEN_STATE),
                        )
                    )
                problems += probs
                if problems or (labelled and unlabelled and with_hidden_state is None):
                    continue  # nothing is kept: only check the rest
                if writer is None:
                    writer = EpisodeWriter(
                        tmp,
                        fps=fps,
                        task=task,
                        repo_id=repo_id,
                        with_hidden_state=bool(
                            e.hidden_state is not None if with_hidden_state is None else with_hidden_state
                        ),
                        robot_type=robot_type,
                    )
                writer.add(e)
            if with_hidden_state is None:
                problems += _label_mix_problems(labelled, unlabelled)
            if n == 0:
                problems.append(Problem(message="no episodes to write, expected at least 1", **where(root)))
            raise_if(problems, f"cannot write {root}")
            assert writer is not None
            writer.close({"created_by": "write_episodes", "repo_id": repo_id, **(dataset_info or {})})
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
    return root

"""Readers of users' episode files: one table per episode (CSV, Parquet), one NPZ archive per episode, or
robomimic-style HDF5 (data/demo_i/..., one file, many demos); ROS bags (bags.py) and LeRobot datasets
(lerobot_source.py) beside them. Each gives `EpisodeSource`s that resolve mapping references to (N, k) float
arrays, with their stream's times for multi-rate recordings (`timed`), or raise `SourceError` naming the
file, episode, row and field.

Rows are 0-based data rows (the CSV header is not a row).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dataset_tools import schema
from dataset_tools.convert.mapping import EXTENSIONS, FORMATS, TIME_UNITS, Mapping, StreamSpec
from dataset_tools.errors import Problem, where
from dataset_tools.optional import import_optional

_INDEXED = re.compile(r"^(.*)\[(\d+)(?::(\d+))?\]$")  # key[i] or key[a:b]


class SourceError(Exception):
    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        super().__init__(str(problem))


class EpisodeSource:
    """One episode of a user's recording. `name` is how the mapping's per-episode values refer to it."""

    file: str
    name: str
    own_times: bool = False  # True: timed streams in seconds by nature (bags, LeRobot), never plain rows

    def columns(self) -> list[str]:
        raise NotImplementedError

    def array(self, ref: str, field: str) -> np.ndarray:
        """(T, k) float64 for one reference."""
        raise NotImplementedError

    def get(self, refs: Any, field: str) -> np.ndarray:
        """(T, k) float64 for a reference or a list of them, concatenated in order."""
        items = [refs] if isinstance(refs, str) else list(refs)
        arrays = [self.array(str(r), field) for r in items]
        lengths = {a.shape[0] for a in arrays}
        if len(lengths) > 1:
            got = ", ".join(f"'{r}': {a.shape[0]}" for r, a in zip(items, arrays, strict=True))
            raise SourceError(
                Problem(
                    message=f"references have different lengths ({got}), expected equal",
                    **where(self.file, self.name, "-", field),
                )
            )
        return np.concatenate(arrays, axis=1)

    def timed(
        self, refs: Any, field: str, group: str, m: Mapping
    ) -> tuple[np.ndarray, np.ndarray, StreamSpec]:
        """(N,) times in s, (N, k) values and the stream of mapping field `group` (multi-rate mappings)."""
        spec = m.stream_for(group)
        if spec is None or spec.timestamp is None:
            raise self._err(
                field,
                f"no times for '{group}': resampling (streams or --fps) needs each field's sample times; "
                "expected a 'timestamp:' reference or a stream under 'streams:' whose 'fields' name it",
            )
        v = self.get(refs, field)
        t = self.get(spec.timestamp, field)
        if t.shape[1] != 1 or t.shape[0] != v.shape[0]:
            raise self._err(
                field,
                f"stream '{spec.name}': {t.shape[0]} x {t.shape[1]} timestamps from {spec.timestamp!r} for "
                f"{v.shape[0]} samples from {refs!r}, expected one timestamp per sample",
            )
        unit = 1.0 if self.own_times else TIME_UNITS[m.time_unit]
        return t[:, 0] * unit, v, spec

    def frame_of(self, refs: Any, field: str, m: Mapping) -> str | None:
        """The frame the values of `refs` are expressed in, as the recording says (None: it does not)."""
        return None

    def child_frame_of(self, refs: Any) -> str | None:
        """The frame whose pose `refs` are, as the recording says (a tf pair's child; None: it does not)."""
        return None

    def rotation(self, parent: str, child: str, m: Mapping) -> tuple[np.ndarray, np.ndarray, str] | None:
        """(N,) times s and (N, 4) wxyz orientations of frame `child` in `parent` recorded in the input,
        and where they came from; None: the input has none."""
        return None

    def event_time(self, topic: str, value: Any) -> float:
        """Time (s) of the first marker message on `topic` (with data == `value` if given): bags only."""
        raise self._err(schema.PHASE, f"boundary 'topic' {topic!r} needs a ROS bag input")

    def _err(self, field: str, msg: str, row: object = "-") -> SourceError:
        return SourceError(Problem(message=msg, **where(self.file, self.name, row, field)))

    def _numeric(self, values: Any, ref: str, field: str) -> np.ndarray:
        a = np.asarray(values)
        if a.dtype.kind in "biuf":
            return a.astype(np.float64)
        flat = a.reshape(a.shape[0], -1) if a.ndim else a.reshape(1, 1)
        for r in range(flat.shape[0]):
            for v in flat[r]:
                try:
                    float(v)
                except (TypeError, ValueError):
                    raise self._err(
                        field, f"{v!r} in '{ref}' is not a number, expected a number", r
                    ) from None
        return a.astype(np.float64)


class TableSource(EpisodeSource):
    def __init__(self, path: Path, fmt: str, delimiter: str | None = None) -> None:
        self.file = str(path)
        self.name = path.stem
        sep = r"\s+" if delimiter is not None and delimiter.isspace() and delimiter != "\t" else delimiter
        try:
            if fmt == "csv":
                self.df = pd.read_csv(path, dtype=str, keep_default_na=False, sep=sep or ",")
            else:
                self.df = pd.read_parquet(path)
        except Exception as e:  # truncated / corrupt files: pyarrow, pandas and OS errors alike
            raise SourceError(
                Problem(
                    message=f"cannot read {fmt} file ({type(e).__name__}: {e}); the file may be truncated or "
                    f"corrupt, expected a complete {fmt} table with a header",
                    **where(path),
                )
            ) from None
        self.truncated_row: int | None = None
        if fmt == "csv" and len(self.df):
            raw = path.read_bytes()
            last = self.df.iloc[-1]
            if not raw.endswith(b"\n") and (last == "").any():
                self.truncated_row = len(self.df) - 1

    def columns(self) -> list[str]:
        return [str(c) for c in self.df.columns]

    def array(self, ref: str, field: str) -> np.ndarray:
        if ref not in self.df.columns:
            raise self._err(field, f"missing column '{ref}'; available columns: {self.columns()}")
        col = self.df[ref]
        if self.truncated_row is not None and col.iloc[self.truncated_row] == "":
            raise self._err(
                field,
                f"row ends early (no value in '{ref}'): the file looks truncated, expected "
                "a complete last row",
                self.truncated_row,
            )
        # text cells: object in pandas 2, the string dtype in pandas 3 (read_csv(dtype=str), parquet strings)
        if col.dtype == object or isinstance(col.dtype, pd.StringDtype):
            out = np.empty(len(col))
            for r, v in enumerate(col.to_numpy()):
                s = str(v).strip()
                if s == "":
                    raise self._err(field, f"empty cell in '{ref}', expected a number", r)
                try:
                    out[r] = float(s)
                except ValueError:
                    raise self._err(
                        field, f"{s!r} in '{ref}' is not a number, expected a number", r
                    ) from None
            return out.reshape(-1, 1)
        return self._numeric(col.to_numpy(), ref, field).reshape(-1, 1)


class ArraySource(EpisodeSource):
    """Named arrays: an NPZ archive or an HDF5 group (references are paths relative to the group)."""

    def __init__(self, file: str, name: str, container: Any) -> None:
        self.file = file
        self.name = name
        self.container = container

    def columns(self) -> list[str]:
        keys: list[str] = []
        c = self.container
        if hasattr(c, "visititems"):
            c.visititems(lambda k, v: keys.append(k) if hasattr(v, "shape") else None)
        else:
            keys = list(c.keys())
        return keys

    def array(self, ref: str, field: str) -> np.ndarray:
        m = _INDEXED.match(ref)
        key, col = (m.group(1), int(m.group(2))) if m else (ref, None)
        stop = int(m.group(3)) if m and m.group(3) is not None else None
        try:
            raw = self.container[key]
            a = np.asarray(raw[()] if hasattr(raw, "shape") and not isinstance(raw, np.ndarray) else raw)
        except KeyError:
            raise self._err(field, f"missing key '{key}'; available keys: {self.columns()}") from None
        except Exception as e:  # corrupt member of the archive
            msg = f"cannot read '{key}' ({type(e).__name__}: {e}); the file may be truncated"
            raise self._err(field, msg) from None
        if a.ndim == 1:
            a = a.reshape(-1, 1)
        if a.ndim != 2:
            raise self._err(field, f"'{key}' has shape {a.shape}, expected (T,) or (T, k)")
        if col is not None:
            end = col + 1 if stop is None else stop
            if col >= a.shape[1] or end > a.shape[1] or end <= col:
                raise self._err(field, f"'{ref}': columns {col}..{end - 1} out of range for shape {a.shape}")
            a = a[:, col:end]
        return self._numeric(a, ref, field)


def is_bag_dir(p: Path) -> bool:
    """A ROS 2 bag: a folder with metadata.yaml (sqlite3 or MCAP storage)."""
    return p.is_dir() and (p / "metadata.yaml").is_file()


def is_lerobot_dir(p: Path) -> bool:
    return p.is_dir() and (p / "meta" / "info.json").is_file()


def detect_format(path: Path, mapping: Mapping) -> str:
    if is_bag_dir(path):
        return mapping.format or "rosbag"
    if is_lerobot_dir(path):
        return mapping.format or "lerobot"
    fmt = mapping.format or EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise SourceError(
            Problem(
                message=f"unknown format '{path.suffix or path.name}', expected one of {', '.join(FORMATS)} "
                f"(extensions {', '.join(sorted(EXTENSIONS))}) or 'format:' in the mapping",
                **where(path),
            )
        )
    return fmt


def _demo_key(name: str) -> tuple[int, str]:
    digits = re.findall(r"\d+", name)
    return (int(digits[-1]) if digits else -1, name)


BAG_STORAGE_SUFFIXES = (".db3", ".mcap")  # ROS 2 bag storage files


def is_bag_without_metadata(p: Path) -> bool:
    """A folder with ROS 2 bag storage files but no metadata.yaml (an interrupted `ros2 bag record`)."""
    return (
        p.is_dir()
        and not (p / "metadata.yaml").is_file()
        and any(c.suffix in BAG_STORAGE_SUFFIXES for c in p.iterdir())
    )


def bag_without_metadata_problem(p: Path) -> Problem:
    mcap = any(c.suffix == ".mcap" for c in p.iterdir())
    return Problem(
        message="ROS 2 bag folder without metadata.yaml (what an interrupted `ros2 bag record` leaves), "
        "expected one: rosbags cannot read the storage file without it; rebuild it with "
        f"`ros2 bag reindex {p}{' -s mcap' if mcap else ''}`",
        **where(p),
    )


def _not_an_input(c: Path, bags: bool, exts: set[str]) -> Problem:
    """Why an entry of an input folder is not converted."""
    if is_bag_without_metadata(c):
        return bag_without_metadata_problem(c)
    if is_lerobot_dir(c):
        why = "a LeRobot dataset inside an input folder: give it as an input of its own"
    elif c.is_dir():
        why = "a folder that is neither a ROS 2 bag (metadata.yaml) nor a LeRobot dataset (meta/info.json)"
    elif bags:
        why = f"not a bag (extension '{c.suffix}'), in a folder of bags"
    else:
        known = sorted(exts)
        why = f"extension '{c.suffix}', expected one of {known} (or 'format:' / 'episodes:' in the mapping)"
    return Problem(message=f"not an episode input: {why}", **where(c))


def expand_inputs(
    inputs: list[str | Path], mapping: Mapping, skipped: list[Problem] | None = None
) -> list[Path]:
    """Files from files and folders (a folder: its files matching `episodes`, or every known extension, or
    its bags). Every other entry of a folder is appended to `skipped` with the reason (not with an
    `episodes:` glob, which chooses; hidden entries and the mapping file itself are never inputs)."""
    files: list[Path] = []
    mapping_file = Path(mapping.path).resolve() if Path(mapping.path).is_file() else None
    for item in inputs:
        p = Path(item)
        if is_bag_dir(p) or is_lerobot_dir(p) or is_bag_without_metadata(p) or not p.is_dir():
            files.append(p)
            continue
        if mapping.episodes:
            files += sorted(p.glob(mapping.episodes))
            continue
        entries = sorted(c for c in p.iterdir() if not c.name.startswith(".") and c.resolve() != mapping_file)
        bags = mapping.format in ("rosbag", None) and any(is_bag_dir(c) for c in entries)
        exts = {e for e, f in EXTENSIONS.items() if mapping.format in (None, f)}
        for c in entries:
            if (is_bag_dir(c) or c.suffix == ".bag") if bags else (c.is_file() and c.suffix.lower() in exts):
                files.append(c)
            elif skipped is not None:
                skipped.append(_not_an_input(c, bags, exts))
    return files


def iter_sources(path: Path, mapping: Mapping) -> Iterator[EpisodeSource]:
    """The episodes in one file (a bag or LeRobot dataset: a folder); `SourceError` if it cannot be opened."""
    repo_id = mapping.format == "lerobot" and not path.exists()  # a Hub repo id, resolved by LeRobot
    if not repo_id and is_bag_without_metadata(path):
        raise SourceError(bag_without_metadata_problem(path))
    if not repo_id and (
        not path.exists() or (path.is_dir() and not (is_bag_dir(path) or is_lerobot_dir(path)))
    ):
        raise SourceError(Problem(message="file not found", **where(path)))
    fmt = "lerobot" if repo_id else detect_format(path, mapping)
    if fmt == "rosbag":
        from dataset_tools.convert.bags import iter_bag_sources

        yield from iter_bag_sources(path, mapping)
    elif fmt == "lerobot":
        from dataset_tools.convert.lerobot_source import iter_lerobot_sources

        yield from iter_lerobot_sources(path, mapping)
    elif fmt in ("csv", "parquet"):
        yield TableSource(path, fmt, mapping.delimiter)
    elif fmt == "npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except Exception as e:
            raise SourceError(
                Problem(
                    message=f"cannot read npz archive ({type(e).__name__}: {e}); the file may be "
                    "truncated or corrupt, expected a complete .npz",
                    **where(path),
                )
            ) from None
        yield ArraySource(str(path), path.stem, arrays)
    else:
        h5py = import_optional("h5py", "reading HDF5 logs")
        try:
            f = h5py.File(path, "r")
        except Exception as e:
            raise SourceError(
                Problem(
                    message=f"cannot read HDF5 file ({type(e).__name__}: {e}); the file may be truncated or "
                    "corrupt, expected robomimic-style data/demo_i groups",
                    **where(path),
                )
            ) from None
        with f:
            if "data" not in f:
                raise SourceError(
                    Problem(
                        message=f"no 'data' group (top-level keys: {list(f.keys())}), "
                        "expected robomimic-style data/demo_i/...",
                        **where(path),
                    )
                )
            for name in sorted(f["data"].keys(), key=_demo_key):
                yield ArraySource(str(path), name, f["data"][name])

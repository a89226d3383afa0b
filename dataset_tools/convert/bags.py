"""ROS 1 bags and ROS 2 bags (sqlite3 or MCAP storage) as episodes, read with `rosbags` (pure Python, no
ROS install needed).

A reference is a topic and a field path inside its messages; its value is every numeric field under that
path, in message order (so `quaternion_order: xyzw` for ROS orientations):

| reference                                  | message type                    | values              |
|--------------------------------------------|---------------------------------|---------------------|
| `/ft.wrench`                               | geometry_msgs/WrenchStamped     | fx fy fz tx ty tz   |
| `/ee_pose.pose.position`                   | geometry_msgs/PoseStamped       | x y z               |
| `/ee_pose.pose.orientation`                | geometry_msgs/PoseStamped       | qx qy qz qw         |
| `/ee_twist.twist`                          | geometry_msgs/TwistStamped      | vx vy vz wx wy wz   |
| `/tf[world->tool0].transform.translation`  | tf2_msgs/TFMessage (`/tf`)      | x y z of world -> tool0 |
| `/ee_tf.transform.rotation`                | geometry_msgs/TransformStamped  | qx qy qz qw         |
| `/phase.data`                              | std_msgs/Int32                  | the value           |

Each topic is one stream (a tf pair on a TFMessage topic is its own stream, e.g. `/tf[world->tool0]`;
the transform must be published directly between the two frames: the tree is not composed). Times are the
messages' **header stamps** (`header.stamp`), not the bag's receive times; a topic without a header
(std_msgs/String, Int32, ...) falls back to its receive times, with a logged warning, as does a stream
with `stamp: receive`. Every time is in seconds from the bag's start (its first receive time).

One bag is one episode (named after the bag), unless `split: {topic: NAME}` cuts it: every message on that
marker topic starts an episode (`<bag>_<i>`, i = 0, 1, ...) that runs until the next marker or the bag's end;
a marker whose data equals `stop_value` only ends the current episode. Each episode reads only the
messages received in its window (plus `SPLIT_MARGIN_S` either side, for header stamps that lag their
receive time) and keeps those stamped inside it.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from dataset_tools import schema
from dataset_tools.convert.mapping import Mapping, StreamSpec
from dataset_tools.convert.resample import orientation_at
from dataset_tools.convert.sources import EpisodeSource, SourceError
from dataset_tools.errors import Problem, where
from dataset_tools.optional import import_optional
from dataset_tools.rotations import quat_conj, quat_mul

logger = logging.getLogger(__name__)

NS: Final = 1_000_000_000
SPLIT_MARGIN_S: Final = 1.0
_REF = re.compile(
    r"^(?P<topic>/[^.\[\]]*)(?:\[(?P<parent>[^\]]+?)->(?P<child>[^\]]+)\])?(?:\.(?P<path>.+))?$"
)


@dataclass(frozen=True)
class BagRef:
    topic: str
    parent: str | None
    child: str | None
    path: str  # "" = the whole message

    @property
    def stream(self) -> str:
        return self.topic if self.parent is None else f"{self.topic}[{self.parent}->{self.child}]"


def parse_ref(ref: str) -> BagRef | None:
    m = _REF.match(ref)
    if m is None:
        return None
    return BagRef(m["topic"], m["parent"], m["child"], m["path"] or "")


def _leaves(obj: Any, prefix: str, out: dict[str, Any]) -> None:
    """Flatten a deserialised message into {path: value} (numbers, strings, numeric arrays as path[i])."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if not f.name.startswith("__"):
                _leaves(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix else f.name, out)
    elif isinstance(obj, np.ndarray) and obj.dtype.kind in "biuf":
        for i, v in enumerate(obj.reshape(-1)):
            out[f"{prefix}[{i}]"] = v
    elif isinstance(obj, bool | int | float | str):
        out[prefix] = obj


@dataclass
class _Topic:
    """One stream's samples in one episode: receive times, header stamps (ns) and flattened messages."""

    receive: np.ndarray  # (N,) int64 ns
    stamps: np.ndarray | None  # (N,) int64 ns, None: no header
    leaves: list[dict[str, Any]]


class _Bag:
    """An open bag: `rosbags.highlevel.AnyReader` and what this bag has."""

    def __init__(self, path: Path, reader: Any) -> None:
        self.path, self.reader = path, reader
        self.start: int = int(reader.start_time)
        self.end: int = int(reader.end_time)
        self.types = {c.topic: c.msgtype for c in reader.connections}
        self.warned: set[str] = set()

    def read(self, topic: str, window: tuple[int, int] | None) -> list[tuple[int, Any]]:
        conns = [c for c in self.reader.connections if c.topic == topic]
        start, stop = (None, None) if window is None else window
        return [
            (int(t), self.reader.deserialize(raw, c.msgtype))
            for c, t, raw in self.reader.messages(connections=conns, start=start, stop=stop)
        ]


class BagSource(EpisodeSource):
    """One episode of a bag: a whole bag, or the part of it between two split markers."""

    own_times = True

    def __init__(self, bag: _Bag, name: str, window: tuple[int, int] | None) -> None:
        self.bag, self.file, self.name, self.window = bag, str(bag.path), name, window
        self._topics: dict[str, _Topic] = {}
        self._pairs: dict[str, set[tuple[str, str]]] = {}

    def columns(self) -> list[str]:
        return sorted(self.bag.types)

    def array(self, ref: str, field: str) -> np.ndarray:
        raise self._err(field, f"'{ref}': a bag is read as timed streams (format rosbag)")

    def _read_window(self) -> tuple[int, int] | None:
        if self.window is None:
            return None
        margin = int(SPLIT_MARGIN_S * NS)
        return self.window[0] - margin, self.window[1] + margin

    def topic(self, ref: BagRef, field: str, spec: StreamSpec) -> _Topic:
        key = ref.stream
        if key in self._topics:
            return self._topics[key]
        if ref.topic not in self.bag.types:
            raise self._err(field, f"no topic '{ref.topic}' in the bag; topics: {self.columns()}")
        receive, stamps, leaves = [], [], []
        pairs: set[tuple[str, str]] = set()  # the (parent, child) pairs a TFMessage topic has
        for t, msg in self.bag.read(ref.topic, self._read_window()):
            items = [msg]
            if ref.parent is not None:
                if not hasattr(msg, "transforms"):
                    raise self._err(
                        field,
                        f"'{ref.stream}': [parent->child] is for tf2_msgs/TFMessage topics, "
                        f"'{ref.topic}' is {self.bag.types[ref.topic]}",
                    )
                pairs.update((tr.header.frame_id, tr.child_frame_id) for tr in msg.transforms)
                items = [
                    tr for tr in msg.transforms
                    if _same_frame(tr.header.frame_id, ref.parent)
                    and _same_frame(tr.child_frame_id, ref.child)
                ]  # fmt: skip
            for it in items:
                flat: dict[str, Any] = {}
                _leaves(it, "", flat)
                receive.append(t)
                sec, nsec = flat.get("header.stamp.sec"), flat.get("header.stamp.nanosec")
                stamps.append(None if sec is None or nsec is None else int(sec) * NS + int(nsec))
                leaves.append(flat)
        if ref.parent is not None and not leaves:
            raise self._err(
                field,
                f"no transform {ref.parent} -> {ref.child} on '{ref.topic}' in this episode: expected "
                "one published directly between these two frames (the tf tree is not composed); the pairs "
                f"there are: {', '.join(f'{a} -> {b}' for a, b in sorted(pairs)) or 'none'}",
            )
        use_header = spec.stamp == "header" and leaves and all(s is not None for s in stamps)
        if not use_header and key not in self.bag.warned:
            self.bag.warned.add(key)
            why = (
                "stamp: receive in the mapping" if spec.stamp == "receive" else "its messages have no header"
            )
            logger.warning("topic '%s' is timed by the bag's receive times (%s), not header stamps", key, why)
        rec = np.asarray(receive, dtype=np.int64)  # (N,)
        st = np.asarray(stamps, dtype=np.int64) if use_header else None  # (N,)
        when = st if st is not None else rec
        if self.window is not None:  # keep what is stamped inside the episode
            keep = (when >= self.window[0]) & (when < self.window[1])
            rec, st = rec[keep], None if st is None else st[keep]
            leaves = [lv for lv, k in zip(leaves, keep, strict=True) if k]
        self._topics[key] = _Topic(rec, st, leaves)
        return self._topics[key]

    def seconds(self, ns: np.ndarray) -> np.ndarray:
        """int ns -> float s from the bag's start (exact integer subtraction first)."""
        return (ns - self.bag.start) / NS

    def timed(
        self, refs: Any, field: str, group: str, m: Mapping
    ) -> tuple[np.ndarray, np.ndarray, StreamSpec]:
        items = [str(refs)] if isinstance(refs, str) else [str(r) for r in refs]
        parsed = [parse_ref(r) for r in items]
        if any(p is None for p in parsed):
            bad = next(r for r, p in zip(items, parsed, strict=True) if p is None)
            raise self._err(
                field,
                f"reference '{bad}', expected '<topic>.<field path>' (e.g. /ft.wrench) or "
                "'<tf topic>[<parent>-><child>].<path>'",
            )
        brefs = [p for p in parsed if p is not None]
        streams = sorted({b.stream for b in brefs})
        if len(streams) != 1:
            raise self._err(field, f"references from streams {streams}, expected one topic per field")
        spec = m.streams.get(streams[0], StreamSpec(name=streams[0]))
        cols: list[np.ndarray] = []
        for b in brefs:
            tp = self.topic(b, field, spec)
            cols.append(self._values(tp, b, field))
        when = tp.stamps if tp.stamps is not None else tp.receive
        return self.seconds(when), np.concatenate(cols, axis=1), dataclasses.replace(spec, name=streams[0])

    def _values(self, tp: _Topic, ref: BagRef, field: str) -> np.ndarray:
        """(N, k): the numeric leaves under `ref.path`, in message order."""
        if not tp.leaves:
            return np.zeros((0, 1))
        first = tp.leaves[0]
        path = ref.path
        names = [
            k for k in first if k == path or not path or k.startswith(f"{path}.") or k.startswith(f"{path}[")
        ]
        names = [k for k in names if not k.startswith("header.")] if not path else names
        if not names:
            raise self._err(
                field, f"no field '{path}' in '{ref.stream}' messages; fields: {sorted(first)[:30]}"
            )
        text = [k for k in names if isinstance(first[k], str)]
        if text:
            raise self._err(field, f"'{ref.stream}.{text[0]}' is text ({first[text[0]]!r}), expected numbers")
        return np.array([[float(lv[k]) for k in names] for lv in tp.leaves], dtype=np.float64)  # (N, k)

    def frame_of(self, refs: Any, field: str, m: Mapping) -> str | None:
        """A tf pair's parent, or the `header.frame_id` of the topic's messages (one frame per topic)."""
        b = _first_ref(refs)
        if b is None:
            return None
        if b.parent is not None:
            return b.parent.strip("/")
        tp = self.topic(b, field, m.streams.get(b.stream, StreamSpec(name=b.stream)))
        if not tp.leaves or "header.frame_id" not in tp.leaves[0]:
            return None
        frames = sorted({str(lv.get("header.frame_id", "")).strip("/") for lv in tp.leaves})
        if len(frames) > 1:
            raise self._err(
                field,
                f"'{b.topic}' messages in frames {frames} (header.frame_id), expected one frame per topic",
            )
        return frames[0] or None

    def child_frame_of(self, refs: Any) -> str | None:
        b = _first_ref(refs)
        return None if b is None or b.child is None else b.child.strip("/")

    def rotation(self, parent: str, child: str, m: Mapping) -> tuple[np.ndarray, np.ndarray, str] | None:
        """The orientation of `child` in `parent` through the tf tree: the shortest chain of transforms
        on the bag's tf2_msgs/TFMessage topics (/tf, /tf_static, ...; each either way round), composed
        at the times of its most often published link (the others slerped onto them, a static one held)."""
        edges: dict[str, list[tuple[str, str, str, bool]]] = {}  # frame -> (topic, from, to, inverted)
        for topic in sorted(t for t, typ in self.bag.types.items() if typ.endswith("TFMessage")):
            for a, c in sorted(self._tf_pairs(topic)):
                edges.setdefault(a, []).append((topic, a, c, False))
                edges.setdefault(c, []).append((topic, c, a, True))
        chain = _path(edges, parent, child)
        if chain is None:
            return None
        links: list[tuple[np.ndarray, np.ndarray]] = []
        for topic, a, c, inverse in chain:
            ref = (
                BagRef(topic, c, a, "transform.rotation")
                if inverse
                else BagRef(topic, a, c, "transform.rotation")
            )
            tp = self.topic(ref, "wrench", StreamSpec(name=ref.stream))
            q = self._values(tp, ref, "wrench")[:, [3, 0, 1, 2]]  # (N, 4) xyzw -> wxyz
            when = tp.stamps if tp.stamps is not None else tp.receive
            links.append((self.seconds(when), quat_conj(q) if inverse else q))
        times = max((t for t, _ in links), key=len)  # (K,)
        total = np.tile([1.0, 0.0, 0.0, 0.0], (times.shape[0], 1))  # (K, 4)
        for t, q in links:
            total = quat_mul(total, orientation_at(t, q, times))  # (K, 4) parent -> ... -> this link's child
        how = " * ".join(
            f"{topic} {a} -> {c}" + (f" (the inverse of {c} -> {a})" if inv else "")
            for topic, a, c, inv in chain
        )
        return times, total, how

    def _tf_pairs(self, topic: str) -> set[tuple[str, str]]:
        """The (parent, child) frame pairs published on a TFMessage topic in this episode's window."""
        if topic not in self._pairs:
            self._pairs[topic] = {
                (tr.header.frame_id.strip("/"), tr.child_frame_id.strip("/"))
                for _, msg in self.bag.read(topic, self._read_window())
                for tr in msg.transforms
            }
        return self._pairs[topic]

    def event_time(self, topic: str, value: Any) -> float:
        """The first marker on `topic` in this episode (with data == `value` if given), in s."""
        ref = BagRef(topic, None, None, "")
        tp = self.topic(ref, schema.PHASE, StreamSpec(name=topic))
        when = tp.stamps if tp.stamps is not None else tp.receive
        for t, lv in zip(when, tp.leaves, strict=True):
            if value is None or _same(lv.get("data"), value):
                return float(self.seconds(np.asarray([t]))[0])
        got = sorted({str(lv.get("data")) for lv in tp.leaves})[:10]
        raise self._err(
            schema.PHASE,
            f"no boundary marker on '{topic}'"
            + ("" if value is None else f" with data {value!r}")
            + f" in this episode (data seen: {got}); expected one message marking the start of the skill",
        )


def _path(
    edges: dict[str, list[tuple[str, str, str, bool]]], start: str, goal: str
) -> list[tuple[str, str, str, bool]] | None:
    """The shortest chain of tf links from frame `start` to `goal` (breadth first), None if none."""
    seen: dict[str, list[tuple[str, str, str, bool]]] = {start: []}
    todo = [start]
    while todo:
        frame = todo.pop(0)
        if frame == goal:
            return seen[frame]
        for link in edges.get(frame, []):
            if link[2] not in seen:
                seen[link[2]] = [*seen[frame], link]
                todo.append(link[2])
    return None


def _same_frame(a: str, b: str | None) -> bool:
    """tf frame names, with or without ROS 1's leading '/'."""
    return b is not None and a.strip("/") == b.strip("/")


def _first_ref(refs: Any) -> BagRef | None:
    return parse_ref(str(refs) if isinstance(refs, str) else str(next(iter(refs))))


def _same(data: Any, value: Any) -> bool:
    if isinstance(data, str) or isinstance(value, str):
        return str(data) == str(value)
    return bool(data == value)


def _open(path: Path) -> Any:
    AnyReader = import_optional("rosbags.highlevel", "reading ROS bags").AnyReader
    typesys = import_optional("rosbags.typesys", "reading ROS bags")
    Stores, get_typestore = typesys.Stores, typesys.get_typestore

    try:
        return AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
    except Exception as e:  # rosbags' reader errors, a missing or corrupt file
        raise SourceError(
            Problem(
                message=f"cannot open bag ({type(e).__name__}: {e}); expected a ROS 2 bag folder "
                "(metadata.yaml + .db3/.mcap) or a ROS 1 .bag file",
                **where(path),
            )
        ) from None


def iter_bag_sources(path: Path, m: Mapping) -> Iterator[BagSource]:
    """The episodes of one bag (the bag stays open while they are converted, one at a time)."""
    reader = _open(path)
    try:
        reader.open()
    except Exception as e:
        raise SourceError(
            Problem(
                message=f"cannot read bag ({type(e).__name__}: {e}); the bag may be truncated", **where(path)
            )
        ) from None
    try:
        bag = _Bag(path, reader)
        name = path.stem if path.suffix == ".bag" else path.name
        if m.split is None:
            yield BagSource(bag, name, None)
            return
        for i, window in enumerate(_split_windows(bag, m.split, path)):
            yield BagSource(bag, f"{name}_{i}", window)
    finally:
        reader.close()


def _split_windows(bag: _Bag, split: dict[str, Any], path: Path) -> list[tuple[int, int]]:
    """[start, stop) ns windows: each marker starts one, the next marker (or the bag's end) stops it."""
    topic, stop_value = str(split["topic"]), split.get("stop_value")
    if topic not in bag.types:
        raise SourceError(
            Problem(
                message=f"no split topic '{topic}' in the bag; topics: {sorted(bag.types)}",
                **where(path, "-", "-", "split"),
            )
        )
    probe = BagSource(bag, "-", None)
    tp = probe.topic(BagRef(topic, None, None, ""), "split", StreamSpec(name=topic))
    when = tp.stamps if tp.stamps is not None else tp.receive
    windows: list[tuple[int, int]] = []
    for i, (t, lv) in enumerate(zip(when, tp.leaves, strict=True)):
        if stop_value is not None and _same(lv.get("data"), stop_value):
            continue
        nxt = int(when[i + 1]) if i + 1 < len(when) else bag.end + 1
        windows.append((int(t), nxt))
    if not windows:
        raise SourceError(
            Problem(
                message=f"no episode start marker on split topic '{topic}', expected at least one",
                **where(path, "-", "-", "split"),
            )
        )
    return windows


# ── writing (tests, examples, benchmarks): small bags from arrays, with rosbags' own writers ─────────────

BAG_STORAGES: Final = ("sqlite3", "mcap", "ros1")


@dataclass(frozen=True)
class TopicData:
    """One topic to write: `kind` wrench (N, 6) | pose (N, 7: x y z qw qx qy qz) | twist (N, 6) |
    tf (N, 7, as pose; `frames` = (parent, child)) | string (`text`) | int32 (N, 1); times (N,) s. A
    wrench, pose or twist is stamped in frame `frames[0]` (header.frame_id)."""

    kind: str
    times: np.ndarray
    values: np.ndarray | None = None
    text: tuple[str, ...] = ()
    frames: tuple[str, str] = ("world", "tool0")


def write_bag(path: str | Path, topics: dict[str, TopicData], storage: str = "sqlite3") -> Path:
    """Write `topics` into a new bag at `path` (a ROS 2 bag folder, or a ROS 1 `.bag` file for 'ros1').

    Header stamps are the given times (s, since the epoch); the receive time of a stamped message is its
    stamp + 1 ms (transport), of an unstamped one (string, int32) its time."""
    typesys = import_optional("rosbags.typesys", "writing ROS bags")
    Stores, get_typestore = typesys.Stores, typesys.get_typestore

    if storage not in BAG_STORAGES:
        raise ValueError(f"storage {storage!r}, expected one of {BAG_STORAGES}")
    ros1 = storage == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    types = {
        "wrench": "geometry_msgs/msg/WrenchStamped",
        "pose": "geometry_msgs/msg/PoseStamped",
        "twist": "geometry_msgs/msg/TwistStamped",
        "tf": "tf2_msgs/msg/TFMessage",
        "string": "std_msgs/msg/String",
        "int32": "std_msgs/msg/Int32",
    }
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]

    def header(ns: int, frame: str) -> Any:
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // NS, nanosec=ns % NS)
        if ros1:
            return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def message(d: TopicData, i: int, ns: int) -> Any:
        v = None if d.values is None else [float(x) for x in d.values[i]]
        if d.kind == "wrench":
            assert v is not None
            w = T["geometry_msgs/msg/Wrench"](
                force=V3(x=v[0], y=v[1], z=v[2]), torque=V3(x=v[3], y=v[4], z=v[5])
            )
            return T[types["wrench"]](header=header(ns, d.frames[0]), wrench=w)
        if d.kind in ("pose", "tf"):
            assert v is not None
            q = Q(x=v[4], y=v[5], z=v[6], w=v[3])
            if d.kind == "pose":
                p = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2]), orientation=q
                )
                return T[types["pose"]](header=header(ns, d.frames[0]), pose=p)
            tr = T["geometry_msgs/msg/Transform"](translation=V3(x=v[0], y=v[1], z=v[2]), rotation=q)
            st = T["geometry_msgs/msg/TransformStamped"](
                header=header(ns, d.frames[0]), child_frame_id=d.frames[1], transform=tr
            )
            return T[types["tf"]](transforms=[st])
        if d.kind == "twist":
            assert v is not None
            tw = T["geometry_msgs/msg/Twist"](
                linear=V3(x=v[0], y=v[1], z=v[2]), angular=V3(x=v[3], y=v[4], z=v[5])
            )
            return T[types["twist"]](header=header(ns, d.frames[0]), twist=tw)
        if d.kind == "string":
            return T[types["string"]](data=d.text[i])
        assert v is not None
        return T[types["int32"]](data=int(v[0]))

    path = Path(path)
    if ros1:
        writer: Any = import_optional("rosbags.rosbag1", "writing ROS 1 bags").Writer(path)
    else:
        rosbag2 = import_optional("rosbags.rosbag2", "writing ROS 2 bags")
        StoragePlugin, Writer = rosbag2.StoragePlugin, rosbag2.Writer
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    records: list[tuple[int, int, Any, Any]] = []
    with writer:
        for k, (topic, d) in enumerate(topics.items()):
            conn = writer.add_connection(topic, types[d.kind], typestore=ts)
            stamped = d.kind not in ("string", "int32")
            for i, t in enumerate(np.asarray(d.times, dtype=np.float64)):
                ns = round(float(t) * NS)
                records.append((ns + (1_000_000 if stamped else 0), k, conn, message(d, i, ns)))
        records.sort(key=lambda r: (r[0], r[1]))
        for recv, _, conn, msg in records:
            writer.write(conn, recv, serialize(msg, conn.msgtype))
    return path

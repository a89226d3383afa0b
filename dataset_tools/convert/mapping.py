"""The mapping file (YAML or JSON) that says where each part of a frame is in a user's recordings.

See docs/dataset-format.md, "Converting recordings", for every key. A field is either one reference
(a column, or an array key giving several columns) or a list of references concatenated in order; a
reference `name[i]` takes column i of a 2-D array, `name[a:b]` columns a..b-1. In a ROS bag a reference is
a topic and a message field path (`/ft.wrench`, `/tf[world->tool0].transform.rotation`, see bags.py).

Without `streams:` a table or array file is one row per control step at `fps` (the single-table mapping);
with `streams:` (always for ROS bags and LeRobot datasets, or with `convert --fps`) every stream keeps its
own timestamps and is resampled onto an `fps` control clock (resample.py).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dataset_tools import schema
from dataset_tools.errors import Problem, raise_if, where

FORMATS = ("csv", "parquet", "npz", "hdf5", "rosbag", "lerobot")
TIMED_FORMATS = ("rosbag", "lerobot")  # inputs whose samples always carry their own times
EXTENSIONS = {
    ".csv": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".npz": "npz",
    ".hdf5": "hdf5",
    ".h5": "hdf5",
    ".hdf": "hdf5",
    ".bag": "rosbag",
}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
SCALE_KEYS = (
    "force",
    "torque",
    "position",
    "linear_velocity",
    "angular_velocity",
    "action_position",
    "action_rotation",
)

Ref = str | list[str]

KNOWN_KEYS = {
    "format",
    "fps",
    "task",
    "episodes",
    "wrench",
    "force",
    "torque",
    "position",
    "orientation",
    "quaternion_order",
    "reference_quaternion",
    "velocity",
    "linear_velocity",
    "angular_velocity",
    "action",
    "target",
    "boundary",
    "timestamp",
    "time_unit",
    "hidden_state",
    "success",
    "scale",
    "repo_id",
    "streams",
    "split",
    "max_trim",
    "delimiter",
    "wrench_frame",
    "base_frame",
    "sensor_in_tool",
}
# What a stream's `fields:` may name ("target" is the commanded pose, "phase" the boundary's phase column).
FIELDS = (
    "wrench",
    "force",
    "torque",
    "position",
    "orientation",
    "velocity",
    "linear_velocity",
    "angular_velocity",
    "action",
    "target",
    "phase",
    "success",
    "hidden_state",
)
STREAM_KEYS = {"timestamp", "fields", "max_gap", "lowpass_hz", "stamp"}
BOUNDARY_KINDS = ("phase_column", "index", "time", "offset", "topic")
DEFAULT_MAX_TRIM = 0.1  # share of an episode the common clock may drop before the episode is refused
DERIVE = "derive"  # velocity: derive -> finite differences of the pose stream
TOOL_FRAME = "tool"  # wrench_frame: the sensor's axes are the tool's (rotated by the EE orientation)
SENSOR_FRAME = "sensor"  # the wrench's frame with sensor_in_tool when neither mapping nor recording names one


@dataclass
class StreamSpec:
    """One stream of a multi-rate recording: where its times are and how to treat them.

    `timestamp` (tables/arrays): the reference of its sample times (`time_unit`); `fields`: the mapping
    fields it carries (None: every field no other stream claims); `max_gap` (s): longest allowed interval
    between two samples (None: 2 control periods); `lowpass_hz`: anti-aliasing cutoff for its continuous
    fields (None: the default, for the wrench only; 0: off); `stamp` (bags): 'header' or 'receive'."""

    name: str
    timestamp: Ref | None = None
    fields: list[str] | None = None
    max_gap: float | None = None
    lowpass_hz: float | None = None
    stamp: str = "header"


@dataclass
class SensorMount:
    """`sensor_in_tool`: the F/T sensor's frame S as seen from the tool (EE) frame E, fixed: the rotation
    R_ES (w, x, y, z: the sensor's axes in the tool's) and the sensor origin's position p in the tool frame
    (m), as a tf `tool -> sensor` transform or a URDF joint from the tool to the sensor gives them."""

    quaternion: list[float]
    translation: list[float]


QUATERNION_ORDERS = ("wxyz", "xyzw")
ORIENTATION_KINDS = ("quaternion", "rotvec", "euler")
# Euler conventions as ROS tf / transforms3d write them: 's' (static axes: extrinsic) or 'r' (rotating axes:
# intrinsic), then the three axes in the order of the three angles (no axis twice in a row)
EULER_FRAMES = {"s": str.lower, "r": str.upper}  # -> scipy's sequence: 'xyz' extrinsic, 'XYZ' intrinsic
EULER_AXES = tuple(
    f + a + b + c for f in EULER_FRAMES for a in "xyz" for b in "xyz" for c in "xyz" if a != b and b != c
)
KIND_NAMES = {"quaternion": "a quaternion", "rotvec": "a rotvec", "euler": "Euler angles"}  # for messages
ORIENTATION_EXPECTED = (
    "{quaternion: [4 refs][, order: wxyz|xyzw]}, {rotvec: [3 refs]} or "
    "{euler: [3 refs], axes: sxyz|rzyx|...[, degrees: true]}"
)


@dataclass
class Orientation:
    """One orientation block (`orientation:` or `target: {orientation:}`): a quaternion, a rotation vector
    or three Euler angles; `order` is this block's quaternion order (None: the mapping's
    `quaternion_order`), as a log may write its measured pose w-first and its commanded pose x-first;
    `axes` is an Euler block's convention (one of `EULER_AXES`) and `degrees` its unit (False: rad)."""

    quaternion: Ref | None = None
    rotvec: Ref | None = None
    euler: Ref | None = None
    order: str | None = None
    axes: str | None = None
    degrees: bool = False

    @property
    def euler_sequence(self) -> str:
        """An Euler block's `axes` as scipy's `Rotation.from_euler` sequence: 'sxyz' -> 'xyz' (extrinsic),
        'rzyx' -> 'ZYX' (intrinsic)."""
        assert self.axes is not None, "an Euler block without axes is refused by parse_mapping"
        return EULER_FRAMES[self.axes[0]](self.axes[1:])


@dataclass
class Mapping:
    path: str
    format: str | None = None
    fps: int = schema.DEFAULT_FPS
    task: str = schema.DEFAULT_TASK
    episodes: str | None = None  # glob of episode files inside an input folder
    force: Ref | None = None
    torque: Ref | None = None
    wrench: Ref | None = None
    position: Ref | None = None
    orientation: Orientation = field(default_factory=Orientation)
    quaternion_order: str = "wxyz"
    reference_quaternion: list[float] | None = None  # R_ref as (w, x, y, z); None: the data's first pose
    reference_origin: str | None = None  # where a reference taken from the data came from (None: mapping)
    velocity: Ref | None = None
    linear_velocity: Ref | None = None
    angular_velocity: Ref | None = None
    action: Ref | None = None
    target_position: Ref | None = None
    target_orientation: Orientation | None = None
    boundary: dict[str, Any] = field(default_factory=dict)
    timestamp: Ref | None = None
    time_unit: str = "s"
    hidden_state: Ref | None = None
    success: Ref | None = None
    scale: dict[str, float] = field(default_factory=dict)
    repo_id: str | None = None
    streams: dict[str, StreamSpec] = field(default_factory=dict)
    split: dict[str, Any] | None = None  # bags: {topic: NAME[, stop_value: V]}, one bag cut into episodes
    fps_given: bool = False  # False: `fps` is the default (a LeRobot input then keeps its own rate)
    max_trim: float = DEFAULT_MAX_TRIM  # streams: the share of an episode's span the clock may drop
    wrench_frame: str | None = None  # the wrench's frame (None: the bag's header.frame_id, else the base)
    base_frame: str | None = None  # the world/base frame (None: the pose's frame, else "world")
    sensor_in_tool: SensorMount | None = None  # the sensor's fixed pose on the tool (torque -> EE origin)
    delimiter: str | None = None  # CSV: the column separator (None: ","; " ": runs of whitespace)
    fps_origin: str | None = None  # where a given `fps` came from, for messages (None: the mapping's `fps:`)
    resample: bool = False  # True: streams with their own times, resampled onto the fps clock

    def with_max_trim(self, max_trim: float | None) -> Mapping:
        """This mapping with another `max_trim` (e.g. `convert --max-trim`; None: unchanged)."""
        if max_trim is None:
            return self
        m = copy.copy(self)
        m.max_trim = float(max_trim)
        return m

    def with_reference(self, q: list[float], origin: str) -> Mapping:
        """This mapping with the reference orientation R_ref taken from the data (`origin` says where)."""
        m = copy.copy(self)
        m.reference_quaternion, m.reference_origin = [float(v) for v in q], origin
        return m

    def with_row_fps(self, fps: int, origin: str) -> Mapping:
        """This mapping with the rate of a table's rows (measured from its times, `origin` says where): rows
        stay frames, later episodes' rows are checked against it."""
        m = copy.copy(self)
        m.fps, m.fps_given, m.fps_origin = fps, True, origin
        return m

    def stream_for(self, name: str) -> StreamSpec | None:
        """The declared stream that carries mapping field `name` (tables/arrays; None: no such stream)."""
        default = None
        for s in self.streams.values():
            if s.fields is None:
                default = s
            elif name in s.fields:
                return s
        return default

    def with_fps(self, fps: int | None) -> Mapping:
        """This mapping with the control rate `fps` (e.g. `convert --fps`): resampled onto that clock."""
        if fps is None:
            return self
        m = copy.copy(self)
        m.fps, m.fps_given = int(fps), True
        if not m.resample:
            m.resample = True
            if not m.streams and m.timestamp is not None:  # one table with a time column: one stream
                m.streams = {"rows": StreamSpec(name="rows", timestamp=m.timestamp)}
        return m


def _orientation(raw: Any, path: str, name: str, problems: list[Problem]) -> Orientation:
    def bad(field: str, msg: str) -> None:
        problems.append(Problem(message=msg, **where(path, "-", "-", field)))

    kinds = [k for k in ORIENTATION_KINDS if isinstance(raw, dict) and k in raw]
    if (
        not isinstance(raw, dict)
        or set(raw) - {*ORIENTATION_KINDS, "order", "axes", "degrees"}
        or len(kinds) != 1
    ):
        bad(name, f"got {raw!r}, expected {ORIENTATION_EXPECTED}")
        return Orientation()
    o = Orientation(quaternion=raw.get("quaternion"), rotvec=raw.get("rotvec"), euler=raw.get("euler"))
    if "order" in raw:
        order = raw["order"]
        if o.quaternion is None:
            bad(
                f"{name}.order",
                f"{order!r} given with {KIND_NAMES[kinds[0]]}, expected no order (it is a quaternion's)",
            )
        elif order not in QUATERNION_ORDERS:
            bad(
                f"{name}.order",
                f"{order!r}, expected 'wxyz' or 'xyzw' (this block's quaternion order; without it the "
                "mapping's quaternion_order)",
            )
        else:
            o.order = str(order)
    for key in ("axes", "degrees"):
        if key in raw and o.euler is None:
            bad(
                f"{name}.{key}",
                f"{raw[key]!r} given with {KIND_NAMES[kinds[0]]}, expected no {key} (it is an Euler block's)",
            )
    if o.euler is not None:
        _euler_convention(raw, o, lambda key, msg: bad(f"{name}.{key}", msg))
    return o


def _euler_convention(raw: dict[str, Any], o: Orientation, bad: Callable[[str, str], None]) -> None:
    """An Euler block's `axes` (required: three angles mean nothing without their convention) and
    `degrees` (optional, default false: radians like every angle in the mapping)."""
    axes = raw.get("axes")
    how = (
        "expected 's' (static axes: extrinsic) or 'r' (rotating axes: intrinsic) then the three axes in the "
        "order of the angles, none twice in a row, e.g. sxyz (roll, pitch, yaw about fixed x, y, z: ROS "
        "tf's default), rzyx (about z, then the new y, then the new x: KUKA's A, B, C) or rzxz; scipy's "
        "'xyz' is sxyz, its 'ZYX' rzyx"
    )
    if axes is None:
        bad("axes", "missing: an Euler block needs its convention; " + how)
    elif axes not in EULER_AXES:
        bad("axes", f"{axes!r}, {how}")
    else:
        o.axes = str(axes)
    degrees = raw.get("degrees", False)
    if not isinstance(degrees, bool):
        bad(
            "degrees",
            f"{degrees!r}, expected true (the angles are in degrees) or false (radians, the default)",
        )
    else:
        o.degrees = degrees


def _sensor_mount(raw: Any, bad: Callable[[str, str], None]) -> SensorMount | None:
    expected = (
        "expected {quaternion: [w, x, y, z], translation: [x, y, z]} (the sensor's frame in the tool frame; "
        "either key may be left out: identity, zero)"
    )
    if not isinstance(raw, dict) or not raw or set(raw) - {"quaternion", "translation"}:
        bad("sensor_in_tool", f"{raw!r}, {expected}")
        return None
    q, p = raw.get("quaternion", [1.0, 0.0, 0.0, 0.0]), raw.get("translation", [0.0, 0.0, 0.0])
    for name, v, n in (("quaternion", q, 4), ("translation", p, 3)):
        if not (isinstance(v, list) and len(v) == n and all(_number(x) for x in v)):
            bad(f"sensor_in_tool.{name}", f"{v!r}, expected {n} numbers; {expected}")
            return None
    if sum(float(v) ** 2 for v in q) < 1e-12:
        bad("sensor_in_tool.quaternion", f"{q!r} is a zero quaternion, expected a rotation (w, x, y, z)")
        return None
    return SensorMount([float(v) for v in q], [float(v) for v in p])


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def parse_mapping(raw: Any, path: str = "<mapping>") -> Mapping:
    """A `Mapping` from a parsed YAML/JSON object; every problem at once in a `DatasetInputError`."""
    p: list[Problem] = []

    def bad(name: str, msg: str) -> None:
        p.append(Problem(message=msg, **where(path, "-", "-", name)))

    if not isinstance(raw, dict):
        raise_if(
            [
                Problem(
                    message=f"top level is {type(raw).__name__}, expected a mapping of keys", **where(path)
                )
            ],
            "invalid mapping file",
        )
    for k in sorted(set(raw) - KNOWN_KEYS):
        bad(k, f"unknown key; expected one of {sorted(KNOWN_KEYS)}")
    m = Mapping(path=path)
    for k in (
        "format",
        "episodes",
        "wrench",
        "force",
        "torque",
        "position",
        "velocity",
        "linear_velocity",
        "angular_velocity",
        "action",
        "timestamp",
        "hidden_state",
        "success",
        "repo_id",
    ):
        if k in raw:
            setattr(m, k, raw[k])
    if m.format is not None and m.format not in FORMATS:
        bad("format", f"unknown format {m.format!r}, expected one of {', '.join(FORMATS)}")
    if "fps" in raw:
        fps = raw["fps"]
        if not isinstance(fps, int | float) or isinstance(fps, bool) or fps <= 0 or fps != int(fps):
            bad("fps", f"{fps!r}, expected a whole number of frames per second >= 1")
        else:
            m.fps, m.fps_given = int(fps), True
    if "max_trim" in raw:
        mt = raw["max_trim"]
        if not isinstance(mt, int | float) or isinstance(mt, bool) or not 0 <= mt <= 1:
            bad("max_trim", f"{mt!r}, expected a share of the episode between 0 and 1 (e.g. 0.1)")
        else:
            m.max_trim = float(mt)
    for k in ("wrench_frame", "base_frame"):
        if k in raw:
            fr = raw[k]
            if not isinstance(fr, str) or not fr.strip("/"):
                bad(
                    k,
                    f"{fr!r}, expected a frame name (e.g. world, base_link, tool0; wrench_frame also 'tool')",
                )
            else:
                setattr(m, k, fr.strip("/"))
    if "sensor_in_tool" in raw:
        m.sensor_in_tool = _sensor_mount(raw["sensor_in_tool"], bad)
    if "delimiter" in raw:
        d = raw["delimiter"]
        if not isinstance(d, str) or d == "" or d == "\n":
            bad("delimiter", f"{d!r}, expected the CSV column separator, e.g. ';', '\\t' or ' ' (whitespace)")
        else:
            m.delimiter = d
    m.task = str(raw.get("task", m.task))
    m.time_unit = str(raw.get("time_unit", "s"))
    if m.time_unit not in TIME_UNITS:
        bad("time_unit", f"{m.time_unit!r}, expected one of {list(TIME_UNITS)}")
    m.quaternion_order = str(raw.get("quaternion_order", "wxyz"))
    if m.quaternion_order not in QUATERNION_ORDERS:
        bad("quaternion_order", f"{m.quaternion_order!r}, expected 'wxyz' or 'xyzw'")
    if "reference_quaternion" in raw:
        rq = raw["reference_quaternion"]
        if rq == "identity":
            m.reference_quaternion = [1.0, 0.0, 0.0, 0.0]
        elif rq == "first":
            pass  # the default: the first pose of the dataset
        elif not (isinstance(rq, list) and len(rq) == 4 and all(isinstance(v, int | float) for v in rq)):
            bad(
                "reference_quaternion",
                f"{rq!r}, expected 4 numbers (w, x, y, z), 'first' (the dataset's first pose, the default) "
                "or 'identity'",
            )
        elif sum(float(v) ** 2 for v in rq) < 1e-12:
            bad("reference_quaternion", f"{rq!r} is a zero quaternion, expected a rotation (w, x, y, z)")
        else:
            m.reference_quaternion = [float(v) for v in rq]
    if "orientation" in raw:
        m.orientation = _orientation(raw["orientation"], path, "orientation", p)
    if "target" in raw:
        t = raw["target"]
        if not isinstance(t, dict) or "position" not in t or "orientation" not in t:
            bad(
                "target",
                f"got {t!r}, expected {{position: [3 refs], orientation: {{quaternion|rotvec|euler: ...}}}}",
            )
        else:
            m.target_position = t["position"]
            m.target_orientation = _orientation(t["orientation"], path, "target.orientation", p)
    sc = raw.get("scale", {}) or {}
    if not isinstance(sc, dict) or any(k not in SCALE_KEYS for k in sc):
        bad("scale", f"got {sc!r}, expected a mapping with keys among {SCALE_KEYS}")
    else:
        m.scale = {k: float(v) for k, v in sc.items()}

    # What makes each part of the frame: exactly one way each.
    if (m.wrench is None) == (m.force is None and m.torque is None) or (
        m.wrench is None and (m.force is None or m.torque is None)
    ):
        bad("wrench", "give either 'wrench' (6 values) or both 'force' (3) and 'torque' (3)")
    if m.position is None:
        bad("position", "missing: expected the 3 references of the EE position (m)")
    if "orientation" not in raw:
        bad("orientation", f"missing: expected {ORIENTATION_EXPECTED}")
    if m.velocity == DERIVE and (m.linear_velocity is not None or m.angular_velocity is not None):
        bad("velocity", "'derive' takes both parts from the pose: give no linear_velocity/angular_velocity")
    elif (m.velocity is None) == (m.linear_velocity is None and m.angular_velocity is None) or (
        m.velocity is None and (m.linear_velocity is None or m.angular_velocity is None)
    ):
        bad(
            "velocity",
            "give either 'velocity' (6 values) or 'linear_velocity' (3) and 'angular_velocity' (3)",
        )
    if (m.action is None) == (m.target_position is None):
        bad(
            "action",
            "give either 'action' (6 values) or 'target' (a commanded pose; action = its per-step "
            "difference)",
        )
    b = raw.get("boundary")
    kinds = [k for k in BOUNDARY_KINDS if k in b] if isinstance(b, dict) else []
    if not isinstance(b, dict) or len(kinds) != 1 or set(b) - {*BOUNDARY_KINDS, "skill_value", "value"}:
        bad(
            "boundary",
            f"got {b!r}, expected exactly one of {{phase_column: NAME}}, {{index: N or "
            "{episode: N}}}, {time: SECONDS or {episode: SECONDS}}, {offset: SECONDS after the first "
            "control tick}, {topic: NAME[, value: V]} (ROS bags: the first marker message)",
        )
    else:
        m.boundary = dict(b)
        if "time" in b and m.timestamp is None and "streams" not in raw and m.format not in TIMED_FORMATS:
            bad("boundary", "'time' needs a 'timestamp' reference")
        if "topic" in b and m.format not in (None, "rosbag"):
            bad("boundary", f"'topic' is for ROS bags, not format {m.format!r}")
    _parse_streams(raw, m, bad)
    if "split" in raw:
        sp = raw["split"]
        if not isinstance(sp, dict) or "topic" not in sp or set(sp) - {"topic", "stop_value"}:
            bad("split", f"got {sp!r}, expected {{topic: NAME[, stop_value: V]}} (a marker topic in a bag)")
        elif m.format not in (None, "rosbag"):
            bad("split", f"'split' cuts ROS bags into episodes, not format {m.format!r}")
        else:
            m.split = dict(sp)
    raise_if(p, "invalid mapping file")
    return m


def _parse_streams(raw: dict[str, Any], m: Mapping, bad: Callable[[str, str], None]) -> None:
    """`streams:` (tables/arrays: name -> {timestamp, fields, ...}; bags: topic -> options)."""
    m.resample = "streams" in raw or m.format in TIMED_FORMATS
    st = raw.get("streams", {}) or {}
    if not isinstance(st, dict):
        bad("streams", f"got {st!r}, expected a mapping of stream name -> {{timestamp: REF, fields: [...]}}")
        return
    for name, spec in st.items():
        key = f"streams.{name}"
        if not isinstance(spec, dict) or set(spec) - STREAM_KEYS:
            bad(key, f"got {spec!r}, expected keys among {sorted(STREAM_KEYS)}")
            continue
        s = StreamSpec(
            name=str(name), timestamp=spec.get("timestamp"), stamp=str(spec.get("stamp", "header"))
        )
        if "fields" in spec:
            f = spec["fields"]
            if not isinstance(f, list) or any(x not in FIELDS for x in f):
                bad(f"{key}.fields", f"got {f!r}, expected a list among {list(FIELDS)}")
            else:
                s.fields = [str(x) for x in f]
        for k in ("max_gap", "lowpass_hz"):
            v = spec.get(k)
            if v is not None and (not isinstance(v, int | float) or isinstance(v, bool) or v < 0):
                bad(f"{key}.{k}", f"{v!r}, expected a number of {'seconds' if k == 'max_gap' else 'Hz'} >= 0")
            elif v is not None:
                setattr(s, k, float(v))
        if s.stamp not in ("header", "receive"):
            bad(f"{key}.stamp", f"{s.stamp!r}, expected 'header' (message header stamps) or 'receive'")
        if m.format in TIMED_FORMATS and s.timestamp is not None:
            bad(f"{key}.timestamp", f"a {m.format} input has its own times: give no 'timestamp'")
        m.streams[s.name] = s
    if m.format in TIMED_FORMATS or not m.streams:
        return
    # tables/arrays: every stream needs its times; every field must have a stream
    defaults = [s.name for s in m.streams.values() if s.fields is None]
    if len(defaults) > 1:
        bad("streams", f"streams {defaults} have no 'fields': at most one stream may carry the rest")
    for s in m.streams.values():
        if s.timestamp is None:
            bad(
                f"streams.{s.name}.timestamp", "missing: expected the reference of this stream's sample times"
            )
    if not defaults:
        used = [f for f in FIELDS if _mapped(m, f)]
        for f in used:
            if m.stream_for(f) is None:
                bad(
                    "streams",
                    f"field '{f}' is in no stream's 'fields': add it to one, or leave one stream "
                    "without 'fields' to carry the rest",
                )


def _mapped(m: Mapping, name: str) -> bool:
    """Whether the mapping reads field `name` from the recording."""
    if name == "target":
        return m.target_position is not None
    if name == "phase":
        return "phase_column" in m.boundary
    if name == "orientation":
        return True
    if name == "velocity":
        return m.velocity is not None and m.velocity != DERIVE
    return getattr(m, name, None) is not None


def load_mapping(path: str | Path) -> Mapping:
    path = Path(path)
    if not path.is_file():
        raise_if([Problem(message="mapping file not found", **where(path))], "invalid mapping file")
    text = path.read_text()
    try:
        if path.suffix == ".json":
            raw = json.loads(text)
        else:
            import yaml

            raw = yaml.safe_load(text)
    except Exception as e:  # yaml.YAMLError, json.JSONDecodeError
        raise_if(
            [Problem(message=f"cannot parse ({e}); expected YAML or JSON", **where(path))],
            "invalid mapping file",
        )
    return parse_mapping(raw, str(path))

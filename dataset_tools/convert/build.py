"""Mapping + one `EpisodeSource` -> one `Episode` in the project's units and frames.

Two readers bring every field to the output's frames: `RowReader` (a single-rate table: rows are frames,
as they were logged) and `StreamReader` (multi-rate streams with their own times, resampled onto the
`fps` control clock by resample.py). The builder declares every field it needs, lets the reader finish
(the stream reader builds the clock only once it knows every stream), then assembles the frame.

Letters: T = frames of the episode (rows, or ticks of the control clock), N = samples of one stream.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from scipy.spatial.transform import Rotation

from dataset_tools import schema
from dataset_tools.convert import resample as rs
from dataset_tools.convert.mapping import (
    DERIVE,
    SENSOR_FRAME,
    TIME_UNITS,
    TOOL_FRAME,
    Mapping,
    Orientation,
    SensorMount,
)
from dataset_tools.convert.sources import EpisodeSource, SourceError
from dataset_tools.episode import Episode, phase_problems
from dataset_tools.errors import Problem, where
from dataset_tools.rotations import normalize, quat_conj, quat_mul, relative_rotvec, rotvec_to_quat
from dataset_tools.validate import NEAR_PI

RATE_MISMATCH: Final = 0.05  # a table's rows may be this share off `fps` (jitter) and still be its frames
MAX_ROW_GAP: Final = 2.5  # a table's rows (its frames) may be this many median intervals apart: 1 row lost
EULER_SLACK: Final = 1e-6  # rad: an Euler angle in radians may be this far beyond 2 pi (rounding)

# prepare(values) -> (values, None) or (None, (message, row)): a field's own check/transform of raw samples
Prepare = Callable[[np.ndarray], tuple[np.ndarray | None, tuple[str, int | None] | None]]


def euler_quaternions(angles: np.ndarray, o: Orientation) -> tuple[np.ndarray | None, tuple[str, int] | None]:
    """(N, 3) Euler angles in the block's convention (`o.axes`, `o.degrees`) -> (N, 4) unit quaternions
    (w, x, y, z), through scipy's `Rotation.from_euler` (exact at every angle, gimbal lock included: only
    the way back to angles is singular there). Angles in radians beyond 2 pi are refused: degrees logged
    without `degrees: true` (a KUKA's A, B, C are)."""
    if not o.degrees:
        far = np.flatnonzero(np.abs(angles).max(axis=1) > 2 * np.pi + EULER_SLACK)
        if far.size:
            k = int(far[0])
            worst = angles[k][np.argmax(np.abs(angles[k]))]
            return None, (
                f"Euler angle {worst:g} rad ({far.size} row(s) beyond 2 pi), "
                "expected radians within [-2 pi, 2 pi]: if the log is in degrees, set `degrees: true` in "
                "this orientation block",
                k,
            )
    xyzw = Rotation.from_euler(o.euler_sequence, angles, degrees=o.degrees).as_quat()  # (N, 4)
    return xyzw[:, [3, 0, 1, 2]], None


def rotvec_quaternions(r: np.ndarray) -> tuple[np.ndarray | None, tuple[str, int] | None]:
    """(N, 3) rotation vectors -> (N, 4) unit quaternions (w, x, y, z). A norm beyond pi + `NEAR_PI` is
    refused: robots (and scipy) write the angle within [0, pi], so three numbers that are not are another
    representation, most likely Euler angles (a KUKA log's A, B, C near -pi), which as a rotation vector
    would be a wrong orientation and rotate the wrench wrong, silently."""
    norm = np.linalg.norm(r, axis=1)  # (N,)
    far = np.flatnonzero(norm > np.pi + NEAR_PI)
    if far.size:
        k = int(far[0])
        return None, (
            f"rotation vector norm {norm[k]:.3f} rad ({far.size} row(s) above pi + {NEAR_PI:g}), expected an "
            "axis * angle with the angle at most pi, as robots write it: if these are Euler angles, map them "
            "as {euler: [...], axes: ...} (e.g. axes: sxyz); a rotation vector unwrapped past pi: write it "
            "as a quaternion",
            k,
        )
    return rotvec_to_quat(r), None


def _per_episode(value: Any, name: str) -> Any:
    """A mapping value that is either one value for all episodes or a {episode name: value} dict."""
    if isinstance(value, dict):
        for k in (name, int(name) if name.isdigit() else None):
            if k is not None and k in value:
                return value[k]
        raise KeyError(name)
    return value


@dataclass
class _Field:
    refs: Any
    group: str  # the mapping field it belongs to (a stream's `fields:` name)
    method: rs.Method | str  # a resample method, or "first" (only the first sample is used)


class RowReader:
    """A single-rate recording: every reference has one value per row, the rows are the frames."""

    def __init__(self, src: EpisodeSource, m: Mapping, problems: list[Problem]) -> None:
        self.src, self.m, self.problems = src, m, problems
        self.T: int | None = None
        self.values: dict[str, np.ndarray] = {}
        self._derived: list[tuple[str, str, Callable[[np.ndarray, np.ndarray], np.ndarray]]] = []

    def err(self, field: str, msg: str, row: object = "-") -> None:
        self.problems.append(Problem(message=msg, **where(self.src.file, self.src.name, row, field)))

    def read(self, refs: Any, field: str, dim: int) -> np.ndarray | None:
        """(T, dim) float64, checked for dimension, length and finite values; None after a problem."""
        try:
            a = self.src.get(refs, field)
        except SourceError as e:
            self.problems.append(e.problem)
            return None
        if a.shape[1] != dim:
            self.err(field, f"{a.shape[1]} value(s) per row from {refs!r}, expected {dim}: check the mapping")
            return None
        if self.T is None:
            self.T = a.shape[0]
        elif a.shape[0] != self.T:
            self.err(
                field, f"{a.shape[0]} rows from {refs!r}, expected {self.T} like the wrench: lengths mismatch"
            )
            return None
        return self._finite(a, refs, field, dim)

    def _finite(self, a: np.ndarray, refs: Any, field: str, dim: int, row0: int = 0) -> np.ndarray | None:
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            r = int(bad[0])
            names = [refs] if isinstance(refs, str) else list(refs)
            c = int(np.flatnonzero(~np.isfinite(a[r]))[0])
            ref = names[c] if len(names) == dim else names[0]
            self.err(field, f"{a[r, c]} in '{ref}', expected a finite number", self._row(field, r))
            return None
        return a

    def _row(self, field: str, r: int) -> object:
        return r

    def declare(
        self, key: str, refs: Any, group: str, dim: int, method: str, prepare: Prepare | None = None
    ) -> None:
        a = self.read(refs, key, dim)
        if a is not None and prepare is not None:
            a, e = prepare(a)
            if e is not None:
                self.err(key, e[0], "-" if e[1] is None else e[1])
        if a is not None:
            self.values[key] = a

    def derive(self, key: str, source: str, fn: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        """A field computed from another one's samples and times (e.g. velocity from the pose), once every
        field is read (`finish`)."""
        self._derived.append((key, source, fn))

    def finish(self) -> None:
        """Derived fields, on the rows' times: the timestamp column (s) if there is one, else row / fps."""
        if self.T is None or self.T < 2:
            return
        t = self.values["timestamp"][:, 0] if "timestamp" in self.values else np.arange(self.T) / self.m.fps
        for key, source, fn in self._derived:
            if source in self.values:
                self.values[key] = fn(t, self.values[source])

    def value(self, key: str) -> np.ndarray | None:
        return self.values.get(key)

    def samples(self, key: str) -> tuple[np.ndarray | None, np.ndarray] | None:
        """A declared field's raw samples: (its times in s, None for rows; (N, D) values)."""
        return None if key not in self.values else (None, self.values[key])

    def replace(self, key: str, values: np.ndarray) -> None:
        """Put transformed raw samples (same shape) in place of a declared field's."""
        self.values[key] = values

    def clock(self) -> np.ndarray | None:
        """(T,) times of the frames in s (None: the mapping has no timestamps)."""
        return self.values["timestamp"][:, 0] if "timestamp" in self.values else None


class StreamReader(RowReader):
    """Streams with their own times: each field read with its stream's times, then resampled."""

    def __init__(self, src: EpisodeSource, m: Mapping, problems: list[Problem]) -> None:
        super().__init__(src, m, problems)
        self.signals: dict[str, tuple[rs.Signal, _Field, float | None, float | None]] = {}
        self.ticks: np.ndarray | None = None
        self.coverage: rs.Coverage | None = None
        self._rows: dict[str, rs.Signal] = {}
        self._checked: set[str] = set()

    def _row(self, field: str, r: int) -> object:
        s = self._rows.get(field)
        return r if s is None else f"{r} (t={s.times[r]:.6f} s)"

    def declare(
        self, key: str, refs: Any, group: str, dim: int, method: str, prepare: Prepare | None = None
    ) -> None:
        try:
            t, v, spec = self.src.timed(refs, key, group, self.m)
        except SourceError as e:
            self.problems.append(e.problem)
            return
        if v.shape[1] != dim:
            self.err(
                key, f"{v.shape[1]} value(s) per sample from {refs!r}, expected {dim}: check the mapping"
            )
            return
        s = rs.Signal(
            times=t, values=v, stream=spec.name, file=self.src.file, episode=self.src.name, field=key
        )
        self._rows[key] = s
        if self._finite(v, refs, key, dim) is None:
            return
        if prepare is not None:
            pv, e = prepare(v)
            if e is not None or pv is None:
                msg, r = e if e is not None else ("cannot prepare values", None)
                self.problems.append(s.err(msg, r))
                return
            s = rs.Signal(times=t, values=pv, stream=s.stream, file=s.file, episode=s.episode, field=key)
        if method != "first" and spec.name not in self._checked:  # once per stream (its fields share times)
            self._checked.add(spec.name)
            self.problems.extend(rs.signal_problems(s, self.m.fps, spec.max_gap))
        cutoff = spec.lowpass_hz
        if method == "linear" and cutoff:  # a stream asked for anti-aliasing of its continuous fields
            method = "lowpass"
        if method == "lowpass" and cutoff == 0:
            method = "linear"
        self.signals[key] = (s, _Field(refs, group, method), cutoff or None, spec.max_gap)

    def derive(self, key: str, source: str, fn: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        if source not in self.signals:
            return
        s, f, cutoff, gap = self.signals[source]
        if s.times.shape[0] < 2 or np.any(np.diff(s.times) <= 0):
            return  # its own problem is already listed
        d = rs.Signal(s.times, fn(s.times, s.values), s.stream, s.file, s.episode, key)
        self.signals[key] = (d, _Field(f.refs, f.group, "lowpass" if cutoff else "linear"), cutoff, gap)

    def finish(self) -> None:
        timed = [s for s, f, _, _ in self.signals.values() if f.method != "first"]
        if self.problems or not timed:
            return
        cutoff_problems = [
            s.err(f"lowpass_hz {c:g} Hz, expected below the target Nyquist frequency {self.m.fps / 2:g} Hz")
            for s, f, c, _ in self.signals.values()
            if c is not None and c >= self.m.fps / 2
        ]
        if cutoff_problems:
            self.problems.extend(cutoff_problems)
            return
        self.ticks, probs = rs.control_clock(timed, self.m.fps, self.src.file, self.src.name)
        self.problems.extend(probs)
        if probs:
            return
        self.coverage = cov = rs.coverage(timed)
        if cov.share > self.m.max_trim:
            allow = np.ceil(cov.share * 100) / 100
            self.err(
                "streams",
                f"{cov.describe()}: {cov.share:.1%} of the episode dropped, more than max_trim "
                f"{self.m.max_trim:g}; expected every stream to cover the episode: cut the recording to "
                f"where every stream has data, or allow it with `max_trim: {allow:g}` in the mapping "
                f"(`--max-trim {allow:g}`)",
            )
            return
        self.T = self.ticks.shape[0]
        for key, (s, f, cutoff, _) in self.signals.items():
            if f.method == "first":
                self.values[key] = s.values[:1]
            else:
                self.values[key] = rs.resample(s, f.method, self.ticks, self.m.fps, cutoff)  # type: ignore[arg-type]

    def clock(self) -> np.ndarray | None:
        return self.ticks

    def samples(self, key: str) -> tuple[np.ndarray | None, np.ndarray] | None:
        if key not in self.signals:
            return None
        s = self.signals[key][0]
        return s.times, s.values

    def replace(self, key: str, values: np.ndarray) -> None:
        s, f, cutoff, gap = self.signals[key]
        self.signals[key] = (dataclasses.replace(s, values=values), f, cutoff, gap)


class _Builder:
    def __init__(self, src: EpisodeSource, m: Mapping) -> None:
        self.src, self.m = src, m
        self.problems: list[Problem] = []
        self.rate: float | None = None  # Hz: a table's rows, measured from its times (no resampling)
        self.wrench_frame: dict[str, str] | None = None  # the frame read or declared, and what was done
        self.reference: list[float] | None = None  # R_ref (w, x, y, z) taken from this episode's first pose
        self.timed = m.resample or src.own_times
        self.r: RowReader = (StreamReader if self.timed else RowReader)(src, m, self.problems)

    def err(self, field: str, msg: str, row: object = "-") -> None:
        self.problems.append(Problem(message=msg, **where(self.src.file, self.src.name, row, field)))

    def quaternions(self, key: str, o: Orientation, group: str, method: str) -> None:
        """Declare an orientation as (N, 4) unit quaternions (w, x, y, z) in the world."""
        if o.quaternion is not None:
            xyzw = (o.order or self.m.quaternion_order) == "xyzw"  # the block's order, else the mapping's

            def prep(q: np.ndarray) -> tuple[np.ndarray | None, tuple[str, int | None] | None]:
                q = q[:, [3, 0, 1, 2]] if xyzw else q  # (N, 4) wxyz
                zero = np.flatnonzero(np.linalg.norm(q, axis=1) < 1e-6)
                if zero.size:
                    return None, ("zero quaternion, expected unit quaternions", int(zero[0]))
                return q / np.linalg.norm(q, axis=1, keepdims=True), None

            self.r.declare(key, o.quaternion, group, 4, method, prep)
        elif o.euler is not None:
            self.r.declare(key, o.euler, group, 3, method, lambda a: euler_quaternions(a, o))
        else:
            self.r.declare(key, o.rotvec, group, 3, method, rotvec_quaternions)

    def declare(self) -> None:
        m, r = self.m, self.r
        if m.wrench is not None:
            r.declare("wrench", m.wrench, "wrench", 6, "lowpass")
        else:
            r.declare("force", m.force, "force", 3, "lowpass")
            r.declare("torque", m.torque, "torque", 3, "lowpass")
        if not self.timed and r.T == 0:
            return
        r.declare("position", m.position, "position", 3, "linear")
        self.quaternions("orientation", m.orientation, "orientation", "slerp")
        if m.velocity == DERIVE:
            r.derive("linear_velocity", "position", rs.linear_velocity)
            r.derive("angular_velocity", "orientation", rs.angular_velocity)
        elif m.velocity is not None:
            r.declare("velocity", m.velocity, "velocity", 6, "linear")
        else:
            r.declare("linear_velocity", m.linear_velocity, "linear_velocity", 3, "linear")
            r.declare("angular_velocity", m.angular_velocity, "angular_velocity", 3, "linear")
        if m.action is not None:
            r.declare("action", m.action, "action", 6, "sum")
        else:
            assert m.target_orientation is not None
            r.declare("target.position", m.target_position, "target", 3, "hold")
            self.quaternions("target.orientation", m.target_orientation, "target", "hold")
        if m.timestamp is not None and not self.timed:
            r.declare("timestamp", m.timestamp, "timestamp", 1, "first")
        if "phase_column" in m.boundary:
            r.declare(schema.PHASE, m.boundary["phase_column"], "phase", 1, "hold", self._phase_values)
        if m.hidden_state is not None:
            r.declare(schema.HIDDEN_STATE, m.hidden_state, "hidden_state", 3, "first")
        if m.success is not None:
            r.declare("success", m.success, "success", 1, "hold")

    def wrench_to_base(self) -> None:
        """Express the wrench in the base frame, on its raw samples (before any filter): the frame is the
        mapping's `wrench_frame`, else what the recording says (a bag's header.frame_id), else the base;
        the base is `base_frame`, else the pose's frame, else "world". A wrench in the tool's frame is
        rotated by the EE orientation, one in another frame through the recording's transforms (a bag's tf
        tree); a frame with neither is refused. Force and torque are rotated; the torque stays about the
        sensor's origin unless `sensor_in_tool` places the sensor on the tool (see `sensor_to_tool`)."""
        m, src, r = self.m, self.src, self.r
        if not self.timed and r.T == 0:
            return  # an empty table: refused below
        keys = ["wrench"] if m.wrench is not None else ["force", "torque"]
        try:
            said = src.frame_of(m.wrench if m.wrench is not None else m.force, keys[0], m)
            base = m.base_frame or src.frame_of(m.position, "position", m) or "world"
        except SourceError as e:
            self.problems.append(e.problem)
            return
        mount = m.sensor_in_tool
        frame = m.wrench_frame or said or (SENSOR_FRAME if mount else base)
        origin = "wrench_frame in the mapping" if m.wrench_frame else "header.frame_id" if said else "assumed"
        known = frame if m.wrench_frame or said or mount else f"{base} (assumed: the recording does not say)"
        self.wrench_frame = {"wrench_frame": known, "wrench_stored_in": base, "wrench_transform": "none"}
        if mount is not None and frame == base:
            self.err(
                keys[0],
                f"wrench in the base frame '{base}' ({origin}), but sensor_in_tool places the sensor on "
                "the tool: remove sensor_in_tool if the wrench is in the base frame already, or correct the "
                "frame",
            )
            return
        if frame == base:
            return
        ee = src.child_frame_of(m.position)
        if mount is not None or frame in (TOOL_FRAME, ee):
            o = r.samples("orientation")
            rot: tuple[np.ndarray | None, np.ndarray] | None = o
            how = "the EE orientation"
            if mount is not None:
                if not self.sensor_to_tool(keys, mount):
                    return
                how += f" * sensor_in_tool (torque about the EE origin: lever arm {mount.translation} m)"
        else:
            found = src.rotation(base, frame, m)
            rot = None if found is None else (found[0], found[1])
            how = "" if found is None else found[2]
        if rot is None:
            self.err(
                keys[0],
                f"wrench in frame '{frame}' ({origin}), not the base frame '{base}', and the recording has "
                f"no transform {base} -> {frame} to express it in '{base}': record one (e.g. on /tf_static), "
                f"set `wrench_frame: {TOOL_FRAME}` if the sensor's axes are the tool's, or `wrench_frame: "
                f"{base}` if the wrench is in the base frame already",
            )
            return
        for key in keys:
            got = r.samples(key)
            if got is None:
                return
            t, v = got
            q = rot[1] if t is None or rot[0] is None else rs.orientation_at(rot[0], rot[1], t)  # (N, 4)
            parts = [rotate(q, v[:, i : i + 3]) for i in range(0, v.shape[1], 3)]  # (N, 3) each
            r.replace(key, np.concatenate(parts, axis=1))
        self.wrench_frame["wrench_transform"] = how

    def sensor_to_tool(self, keys: list[str], mount: SensorMount) -> bool:
        """The raw wrench from the sensor frame S into the tool frame E, about E's origin: with R_ES and p
        (S's origin in E) from `sensor_in_tool`, f_E = R_ES f_S and tau_E = R_ES tau_S + p x f_E, the moment
        of f about E's origin (the rigid-body transport of a wrench; tau_B = R_BE R_ES (tau_S + p_S x f_S)
        with p_S = R_ES^T p once the EE orientation has rotated it). Raw units: p x f is taken in N m and
        brought back into the torque's units, so that `scale` applies afterwards as usual."""
        r, sc = self.r, self.m.scale.get
        got = [r.samples(k) for k in keys]
        if any(g is None for g in got):
            return False
        times = [g[0] for g in got if g is not None]
        if len(times) == 2 and not (
            (times[0] is None and times[1] is None)
            or (times[0] is not None and times[1] is not None and np.array_equal(times[0], times[1]))
        ):
            self.err(
                keys[1],
                "sensor_in_tool needs the force and the torque at the same samples (the lever arm p x f), "
                "but they come from different streams: map them from one stream (e.g. one WrenchStamped "
                "topic)",
            )
            return False
        v = np.concatenate([g[1] for g in got if g is not None], axis=1)  # (N, 6) raw, sensor frame
        q = np.repeat(normalize(np.asarray(mount.quaternion))[None], len(v), axis=0)  # (N, 4) R_ES
        f = rotate(q, v[:, :3])  # (N, 3) f_E
        tau = rotate(q, v[:, 3:]) + np.cross(np.asarray(mount.translation), f) * (
            sc("force", 1.0) / sc("torque", 1.0)
        )  # (N, 3) tau_E about the EE origin, raw torque units
        if len(keys) == 1:
            r.replace(keys[0], np.concatenate([f, tau], axis=1))
        else:
            r.replace(keys[0], f)
            r.replace(keys[1], tau)
        return True

    def _phase_values(self, v: np.ndarray) -> tuple[np.ndarray | None, tuple[str, int | None] | None]:
        b = self.m.boundary
        skill = float(b.get("skill_value", schema.PHASE_SKILL))
        explore = schema.PHASE_EXPLORATION if skill != schema.PHASE_EXPLORATION else 1.0
        odd = np.flatnonzero(~np.isin(v[:, 0], (explore, skill)))
        if odd.size:
            r = int(odd[0])
            return None, (
                f"phase value {v[r, 0]} in '{b['phase_column']}', expected {explore} (exploration) or "
                f"{skill} (skill)",
                r,
            )
        return (v == skill).astype(np.float64), None

    def build(self) -> Episode | None:
        m, s, r = self.m, self.src, self.r
        sc = m.scale.get
        self.declare()
        if not self.problems:
            self.wrench_to_base()
        if not self.timed and r.T == 0:
            self.err(
                schema.OBS_STATE,
                "empty episode (0 rows), expected at least 2: one exploration and one skill step",
            )
            return None
        if not self.timed and m.timestamp is not None:
            self._check_row_times()
        r.finish()
        if self.problems:
            return None
        v = r.value
        if m.wrench is not None:
            wrench = v("wrench")
        else:
            f, t = v("force"), v("torque")
            wrench = None if f is None or t is None else np.concatenate([f, t], axis=1)
        if m.velocity is None or m.velocity == DERIVE:
            lv, av = v("linear_velocity"), v("angular_velocity")
            vel = None if lv is None or av is None else np.concatenate([lv, av], axis=1)
        else:
            vel = v("velocity")
        pos, q = v("position"), v("orientation")
        if wrench is None or pos is None or q is None or vel is None:
            return None
        wrench = wrench * np.repeat([sc("force", 1.0), sc("torque", 1.0)], 3)  # (T, 6)
        lin = sc("position", 1.0) if m.velocity == DERIVE else sc("linear_velocity", 1.0)
        vel = vel * np.repeat(
            [lin, 1.0 if m.velocity == DERIVE else sc("angular_velocity", 1.0)], 3
        )  # (T, 6)
        pos = pos * sc("position", 1.0)  # (T, 3)
        if m.reference_quaternion is None:  # the default: R_ref = the dataset's first pose (this one's)
            self.reference = [float(v) for v in q[0]]
        ref = np.asarray(m.reference_quaternion if m.reference_quaternion is not None else self.reference)
        rot = relative_rotvec(q, ref)  # (T, 3) rotation vector of R_ref^T R
        self._check_continuity(rot, q)
        a_scale = np.repeat([sc("action_position", sc("position", 1.0)), sc("action_rotation", 1.0)], 3)
        if m.action is not None:
            action = v("action")
            if action is None:
                return None
            action = action * a_scale
        else:
            tp, tq = v("target.position"), v("target.orientation")
            if tp is None or tq is None:
                return None
            tp = tp * sc("action_position", sc("position", 1.0))
            target = np.concatenate([tp, relative_rotvec(tq, ref)], axis=1)  # (T, 6) c_t
            prev = np.concatenate([np.concatenate([pos[:1], rot[:1]], axis=1), target[:-1]])  # (T, 6)
            action = target - prev  # a_0 = c_0 - pose_0, a_t = c_t - c_{t-1}
        phases = self.phases()
        h = v(schema.HIDDEN_STATE)
        hidden = None if h is None else h[0].astype(np.float32)
        ok = v("success")
        success = True if ok is None else bool(ok[-1, 0] != 0)
        if self.problems or phases is None:
            return None
        states = np.concatenate([wrench, pos, rot, vel], axis=1).astype(np.float32)  # (T, 18)
        return Episode(
            states=states,
            actions=action.astype(np.float32),
            phases=phases,
            hidden_state=hidden,
            success=success,
            task=m.task,
            source=f"{s.file}#{s.name}" if s.name != Path(s.file).stem else s.file,
        )

    def _check_continuity(self, rot: np.ndarray, q: np.ndarray) -> None:
        """Refuse a rotation vector within `NEAR_PI` of pi (rot (T, 3), q (T, 4) world wxyz): there it wraps
        by 2 pi from one frame to the next (a silent flip of the state and of the actions). The fix names
        this episode's mean orientation as a reference when that keeps the episode away from pi."""
        norm = np.linalg.norm(rot, axis=1)  # (T,)
        near = np.flatnonzero(norm > np.pi - NEAR_PI)
        if not near.size:
            return
        k = int(near[0])
        clock = self.r.clock()
        at = k if clock is None else f"{k} (t={clock[k]:.6f} s)"
        qa = q * np.where(q @ q[0] < 0, -1.0, 1.0)[:, None]  # (T, 4) on q[0]'s hemisphere
        mean = qa.sum(axis=0) / np.linalg.norm(qa.sum(axis=0))  # (4,) the chordal mean
        spread = float(np.linalg.norm(relative_rotvec(q, mean), axis=1).max())  # rad
        origin = self.m.reference_origin or (
            "the mapping's reference_quaternion"
            if self.m.reference_quaternion is not None
            else "this first pose"
        )
        fix = (
            f"set reference_quaternion: [{', '.join(f'{v:.6f}' for v in mean)}] in the mapping (this "
            f"episode's mean orientation: it keeps the episode within {spread:.3f} rad)"
            if spread < np.pi - NEAR_PI
            else f"the episode turns too far for one reference (at least {spread:.3f} rad from its mean "
            "orientation): cut it where it turns"
        )
        self.err(
            "orientation",
            f"rotation vector norm {norm[k]:.3f} rad, within {NEAR_PI:g} rad of pi from R_ref ({origin}) "
            f"({near.size} frame(s)), expected below {np.pi - NEAR_PI:.3f}: there it wraps by 2 pi from one "
            f"frame to the next; {fix}",
            at,
        )

    def _check_row_times(self) -> None:
        """Times strictly increasing, and the rows' rate (1 / median interval) the frames' rate: `fps` if
        given (within `RATE_MISMATCH`), else measured here (`self.rate`) for `Conversion` to store."""
        t = self.r.value("timestamp")
        if t is None:
            return
        t = t[:, 0] * TIME_UNITS[self.m.time_unit]
        self.r.values["timestamp"] = t[:, None]
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            i = int(back[0]) + 1
            self.err("timestamp", f"{t[i]} s after {t[i - 1]} s, expected strictly increasing timestamps", i)
            return
        if t.shape[0] < 2:
            return
        dt = np.diff(t)  # (T - 1,)
        self.rate = float(1.0 / np.median(dt))
        m = self.m
        gaps = np.flatnonzero(dt > MAX_ROW_GAP * np.median(dt))
        if gaps.size:
            i = int(gaps[0]) + 1
            lost = round(dt[i - 1] * self.rate) - 1
            self.err(
                "timestamp",
                f"gap of {dt[i - 1]:.6f} s between rows {i - 1} and {i} (about {lost} row(s) missing; "
                f"{gaps.size} such gap(s)), expected rows about {1 / self.rate:.6f} s apart: "
                "without --fps every row is one frame, so the stored timestamps would leave the gap out; "
                "resample with `--fps N` (it bridges gaps up to a stream's max_gap), or cut the episode at "
                "the gap",
                i,
            )
        if m.fps_given and abs(self.rate - m.fps) > RATE_MISMATCH * m.fps:
            if m.fps_origin is None:
                origin = f"fps: {m.fps} in the mapping"
                fix = f"correct the mapping's fps to {whole_rate(self.rate) or self.rate} (or remove it)"
            else:
                origin = m.fps_origin
                fix = "convert the episodes of each rate separately"
            self.err(
                "timestamp",
                f"rows logged at {self.rate:.3f} Hz (1 / median interval of {m.timestamp!r}), but the "
                f"frames are at {m.fps} Hz ({origin}): without --fps every row is one frame, so the rates "
                f"must agree within {RATE_MISMATCH:.0%}; resample with `--fps {m.fps}`, or {fix}",
            )

    def phases(self) -> np.ndarray | None:
        b, s, T = self.m.boundary, self.src, self.r.T
        if T is None:
            return None
        clock = self.r.clock()
        try:
            if "phase_column" in b:
                col = self.r.value(schema.PHASE)
                if col is None:
                    return None
                p = col[:, 0].astype(np.float32)
            elif "index" in b:
                k = int(_per_episode(b["index"], s.name))
                if not 0 < k < T:
                    self.err(
                        schema.PHASE,
                        f"boundary index {k}, expected 0 < index < {T} (the first skill row, "
                        "so both parts are non-empty)",
                    )
                    return None
                p = (np.arange(T) >= k).astype(np.float32)
            else:
                if clock is None:
                    return None
                if "offset" in b:
                    t_b = clock[0] + float(_per_episode(b["offset"], s.name))
                elif "topic" in b:
                    try:
                        t_b = s.event_time(str(b["topic"]), b.get("value"))
                    except SourceError as e:
                        self.problems.append(e.problem)
                        return None
                else:
                    unit = 1.0 if self.src.own_times else TIME_UNITS[self.m.time_unit]
                    t_b = float(_per_episode(b["time"], s.name)) * unit
                p = (clock >= t_b - rs.TIME_TOLERANCE).astype(np.float32)
        except KeyError:
            self.err(
                schema.PHASE,
                f"no boundary given for episode '{s.name}' in the mapping, expected a key "
                f"'{s.name}' under boundary",
            )
            return None
        probs = phase_problems(p, s.file, s.name)
        if probs and any(k in b for k in ("time", "offset", "topic")):
            kind = next(k for k in ("time", "offset", "topic") if k in b)
            span = "" if clock is None else f" (frames from {clock[0]:.6f} s to {clock[-1]:.6f} s)"
            value = b[kind] if kind == "topic" else _per_episode(b[kind], s.name)  # this episode's
            probs = [
                Problem(
                    message=f"boundary {kind} {value!r} leaves one part empty, expected a boundary "
                    f"strictly inside the episode{span}",
                    **where(s.file, s.name, "-", schema.PHASE),
                )
            ]
        self.problems += probs
        return None if probs else p


@dataclass
class Built:
    """One source's episode (None after a problem), every problem, and what `Conversion` reports: the
    rows' measured rate (Hz; a table with times, not resampled) and what the common clock kept of its
    streams (resampled)."""

    episode: Episode | None
    problems: list[Problem]
    rate: float | None = None
    coverage: rs.Coverage | None = None
    wrench_frame: dict[str, str] | None = None  # for the sidecar: the wrench's frame and its transform
    reference: list[float] | None = None  # R_ref (w, x, y, z) taken from its first pose (no reference given)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz and (N, 3) vectors in the rotated frame -> (N, 3) the same vectors in the outer frame."""
    pure = np.concatenate([np.zeros((v.shape[0], 1)), v], axis=1)  # (N, 4)
    return quat_mul(quat_mul(q, pure), quat_conj(q))[:, 1:]  # (N, 3)


def whole_rate(rate: float) -> int | None:
    """The whole number of frames per second within `RATE_MISMATCH` of `rate` (LeRobot stores an integer
    fps), or None."""
    n = int(np.floor(rate + 0.5))
    return n if n >= 1 and abs(rate - n) <= RATE_MISMATCH * n else None


def episode_from_source(src: EpisodeSource, mapping: Mapping) -> Built:
    b = _Builder(src, mapping)
    ep = b.build()
    cov = b.r.coverage if isinstance(b.r, StreamReader) else None
    return Built(ep, b.problems, b.rate, cov, b.wrench_frame, b.reference)

"""Mapping + one `EpisodeSource` -> one `Episode` in the project's units and frames.

Letters: T = rows of the episode.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dataset_tools import schema
from dataset_tools.convert.mapping import TIME_UNITS, Mapping, Orientation
from dataset_tools.convert.sources import EpisodeSource, SourceError
from dataset_tools.episode import Episode, phase_problems
from dataset_tools.errors import Problem, where
from dataset_tools.rotations import relative_rotvec, rotvec_to_quat


def _per_episode(value: Any, name: str) -> Any:
    """A mapping value that is either one value for all episodes or a {episode name: value} dict."""
    if isinstance(value, dict):
        if name not in value:
            raise KeyError(name)
        return value[name]
    return value


class _Builder:
    def __init__(self, src: EpisodeSource, m: Mapping) -> None:
        self.src, self.m = src, m
        self.problems: list[Problem] = []
        self.T: int | None = None

    def err(self, field: str, msg: str, row: object = "-") -> None:
        self.problems.append(Problem(message=msg, **where(self.src.file, self.src.name, row, field)))

    def get(self, refs: Any, field: str, dim: int, scale: float = 1.0) -> np.ndarray | None:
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
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            r = int(bad[0])
            names = [refs] if isinstance(refs, str) else list(refs)
            c = int(np.flatnonzero(~np.isfinite(a[r]))[0])
            ref = names[c] if len(names) == dim else names[0]
            self.err(field, f"{a[r, c]} in '{ref}', expected a finite number", r)
            return None
        return a * scale

    def orientation(self, o: Orientation, field: str) -> np.ndarray | None:
        """(T, 3) rotation vector of R_ref^T R."""
        qref = self.m.reference_quaternion
        if o.quaternion is not None:
            q = self.get(o.quaternion, field, 4)
            if q is None:
                return None
            if self.m.quaternion_order == "xyzw":
                q = q[:, [3, 0, 1, 2]]  # (T, 4) wxyz
            norms = np.linalg.norm(q, axis=1)
            if np.any(norms < 1e-6):
                self.err(field, "zero quaternion, expected unit quaternions", int(np.argmax(norms < 1e-6)))
                return None
            return relative_rotvec(q, qref)
        r = self.get(o.rotvec, field, 3)
        if r is None:
            return None
        return r if qref is None else relative_rotvec(rotvec_to_quat(r), qref)

    def build(self) -> Episode | None:
        m, s = self.m, self.src
        sc = m.scale.get
        if m.wrench is not None:
            wrench = self.get(m.wrench, "wrench", 6)
            if wrench is not None:
                wrench = wrench * np.repeat([sc("force", 1.0), sc("torque", 1.0)], 3)
        else:
            f = self.get(m.force, "force", 3, sc("force", 1.0))
            t = self.get(m.torque, "torque", 3, sc("torque", 1.0))
            wrench = None if f is None or t is None else np.concatenate([f, t], axis=1)
        if self.T == 0:
            self.err(
                schema.OBS_STATE,
                "empty episode (0 rows), expected at least 2: one exploration and one skill step",
            )
            return None
        pos = self.get(m.position, "position", 3, sc("position", 1.0))
        rot = self.orientation(m.orientation, "orientation")
        if m.velocity is not None:
            vel = self.get(m.velocity, "velocity", 6)
            if vel is not None:
                vel = vel * np.repeat([sc("linear_velocity", 1.0), sc("angular_velocity", 1.0)], 3)
        else:
            lv = self.get(m.linear_velocity, "linear_velocity", 3, sc("linear_velocity", 1.0))
            av = self.get(m.angular_velocity, "angular_velocity", 3, sc("angular_velocity", 1.0))
            vel = None if lv is None or av is None else np.concatenate([lv, av], axis=1)
        a_scale = np.repeat([sc("action_position", sc("position", 1.0)), sc("action_rotation", 1.0)], 3)
        action = None
        if m.action is not None:
            action = self.get(m.action, "action", 6)
            action = None if action is None else action * a_scale
        else:
            assert m.target_orientation is not None
            tp = self.get(m.target_position, "target.position", 3, sc("action_position", sc("position", 1.0)))
            tr = self.orientation(m.target_orientation, "target.orientation")
            if tp is not None and tr is not None and pos is not None and rot is not None:
                target = np.concatenate([tp, tr], axis=1)  # (T, 6) commanded pose c_t
                prev = np.concatenate([np.concatenate([pos[:1], rot[:1]], axis=1), target[:-1]])  # (T, 6)
                action = target - prev  # a_0 = c_0 - pose_0, a_t = c_t - c_{t-1}
        times = None
        if m.timestamp is not None:
            times = self.get(m.timestamp, "timestamp", 1, TIME_UNITS[m.time_unit])
            if times is not None:
                times = times[:, 0]
                back = np.flatnonzero(np.diff(times) <= 0)
                if back.size:
                    r = int(back[0]) + 1
                    self.err(
                        "timestamp",
                        f"{times[r]} s after {times[r - 1]} s, expected strictly increasing timestamps",
                        r,
                    )
        phases = self.phases(times)
        hidden = None
        if m.hidden_state is not None:
            h = self.get(m.hidden_state, schema.HIDDEN_STATE, 3)
            hidden = None if h is None else h[0].astype(np.float32)
        success = True
        if m.success is not None:
            v = self.get(m.success, "success", 1)
            success = bool(v is None or v[-1, 0] != 0)
        if self.problems or wrench is None or pos is None or rot is None or vel is None or action is None:
            return None
        if phases is None:
            return None
        states = np.concatenate([wrench, pos, rot, vel], axis=1).astype(np.float32)  # (T, 18)
        return Episode(
            states=states,
            actions=action.astype(np.float32),
            phases=phases,
            hidden_state=hidden,
            success=success,
            task=m.task,
            source=f"{s.file}#{s.name}" if s.name != _stem(s.file) else s.file,
        )

    def phases(self, times: np.ndarray | None) -> np.ndarray | None:
        b, s, T = self.m.boundary, self.src, self.T
        if T is None:
            return None
        try:
            if "phase_column" in b:
                v = self.get(b["phase_column"], schema.PHASE, 1)
                if v is None:
                    return None
                skill = float(b.get("skill_value", schema.PHASE_SKILL))
                explore = schema.PHASE_EXPLORATION if skill != schema.PHASE_EXPLORATION else 1.0
                odd = np.flatnonzero(~np.isin(v[:, 0], (explore, skill)))
                if odd.size:
                    r = int(odd[0])
                    self.err(
                        schema.PHASE,
                        f"phase value {v[r, 0]} in '{b['phase_column']}', expected "
                        f"{explore} (exploration) or {skill} (skill)",
                        r,
                    )
                    return None
                p = (v[:, 0] == skill).astype(np.float32)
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
                t_b = float(_per_episode(b["time"], s.name)) * TIME_UNITS[self.m.time_unit]
                if times is None:
                    return None
                p = (times >= t_b).astype(np.float32)
        except KeyError:
            self.err(
                schema.PHASE,
                f"no boundary given for episode '{s.name}' in the mapping, expected a key "
                f"'{s.name}' under boundary",
            )
            return None
        probs = phase_problems(p, s.file, s.name)
        if probs and "time" in b:
            probs = [
                Problem(
                    message=f"boundary time {b['time']!r} leaves one part empty, expected a time "
                    "strictly inside the episode",
                    **where(s.file, s.name, "-", schema.PHASE),
                )
            ]
        self.problems += probs
        return None if probs else p


def _stem(file: str) -> str:
    from pathlib import Path

    return Path(file).stem


def episode_from_source(src: EpisodeSource, mapping: Mapping) -> tuple[Episode | None, list[Problem]]:
    b = _Builder(src, mapping)
    ep = b.build()
    return ep, b.problems

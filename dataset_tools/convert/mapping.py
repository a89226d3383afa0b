"""The mapping file (YAML or JSON) that says where each part of a frame is in a user's recordings.

See docs/dataset-format.md, "Converting recordings", for every key. A field is either one reference
(a column, or an array key giving several columns) or a list of references concatenated in order; a
reference `name[i]` takes column i of a 2-D array.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dataset_tools import schema
from dataset_tools.errors import Problem, raise_if, where

FORMATS = ("csv", "parquet", "npz", "hdf5")
EXTENSIONS = {
    ".csv": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".npz": "npz",
    ".hdf5": "hdf5",
    ".h5": "hdf5",
    ".hdf": "hdf5",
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
}


@dataclass
class Orientation:
    quaternion: Ref | None = None
    rotvec: Ref | None = None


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
    reference_quaternion: list[float] | None = None  # R_ref as (w, x, y, z); None = identity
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


def _orientation(raw: Any, path: str, name: str, problems: list[Problem]) -> Orientation:
    if not isinstance(raw, dict) or set(raw) - {"quaternion", "rotvec"} or len(raw) != 1:
        problems.append(
            Problem(
                message=f"got {raw!r}, expected {{quaternion: [4 refs]}} or {{rotvec: [3 refs]}}",
                **where(path, "-", "-", name),
            )
        )
        return Orientation()
    return Orientation(quaternion=raw.get("quaternion"), rotvec=raw.get("rotvec"))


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
    m.fps = int(raw.get("fps", m.fps))
    m.task = str(raw.get("task", m.task))
    m.time_unit = str(raw.get("time_unit", "s"))
    if m.time_unit not in TIME_UNITS:
        bad("time_unit", f"{m.time_unit!r}, expected one of {list(TIME_UNITS)}")
    m.quaternion_order = str(raw.get("quaternion_order", "wxyz"))
    if m.quaternion_order not in ("wxyz", "xyzw"):
        bad("quaternion_order", f"{m.quaternion_order!r}, expected 'wxyz' or 'xyzw'")
    if "reference_quaternion" in raw:
        rq = raw["reference_quaternion"]
        if not (isinstance(rq, list) and len(rq) == 4 and all(isinstance(v, int | float) for v in rq)):
            bad("reference_quaternion", f"{rq!r}, expected 4 numbers (w, x, y, z)")
        else:
            m.reference_quaternion = [float(v) for v in rq]
    if "orientation" in raw:
        m.orientation = _orientation(raw["orientation"], path, "orientation", p)
    if "target" in raw:
        t = raw["target"]
        if not isinstance(t, dict) or "position" not in t or "orientation" not in t:
            bad(
                "target",
                f"got {t!r}, expected {{position: [3 refs], orientation: {{quaternion|rotvec: ...}}}}",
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
    if (m.orientation.quaternion is None) == (m.orientation.rotvec is None):
        bad("orientation", "missing: expected {quaternion: [qw, qx, qy, qz]} or {rotvec: [rx, ry, rz]}")
    if (m.velocity is None) == (m.linear_velocity is None and m.angular_velocity is None) or (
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
    kinds = ("phase_column", "index", "time")
    if not isinstance(b, dict) or len([k for k in kinds if k in b]) != 1 or set(b) - {*kinds, "skill_value"}:
        bad(
            "boundary",
            f"got {b!r}, expected exactly one of {{phase_column: NAME}}, {{index: N or "
            "{episode: N}}}, {time: SECONDS or {episode: SECONDS}}",
        )
    else:
        m.boundary = dict(b)
        if "time" in b and m.timestamp is None:
            bad("boundary", "'time' needs a 'timestamp' reference")
    raise_if(p, "invalid mapping file")
    return m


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

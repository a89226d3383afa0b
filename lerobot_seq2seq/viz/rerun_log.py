"""The rerun side of a replay (docs/replay.md has the entity paths): the SDK's lazy import with an install
hint (`import_rerun`), the default layout (`make_blueprint`), the entities of a `Trace` on the timelines
`frame_index` (sequence) and `timestamp` (seconds from the episode start) (`log_trace`), and where the
recording goes: a file, a spawned viewer or a served one (`Output`, `send`).

rerun is imported only when a recording is made (`import_rerun`): it is an optional dependency and takes
seconds to import.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.viz.trace import Trace

APP_ID = "seq2seq_replay"
FORCE_ARROW_SCALE = 0.01  # m of arrow per N
EXPLORATION_COLOR = (60, 140, 255)
SKILL_COLOR = (255, 150, 40)
ESTIMATE_COLOR = (230, 70, 200)

RERUN_HINT = (
    "seq2seq-replay needs the rerun SDK, which is not installed: pip install 'rerun-sdk>=0.24,<0.34' "
    "(or pip install 'lerobot[viz]')."
)


def import_rerun() -> tuple[Any, Any]:
    """rerun and rerun.blueprint, imported only when needed, with an install hint if missing."""
    try:
        # optional (lerobot[viz]) and seconds to import: only when a recording is made
        import rerun as rr  # noqa: PLC0415
        import rerun.blueprint as rrb  # noqa: PLC0415
    except ImportError as exc:
        raise ImportError(RERUN_HINT) from exc
    return rr, rrb


def make_blueprint(trace: Trace) -> Any:
    """The default layout: wrench and phase | 3D view and latent error | camera, pose, actions, plan."""
    _, rrb = import_rerun()
    left = rrb.Vertical(
        rrb.TimeSeriesView(origin="/wrench/force", name="Force (N)"),
        rrb.TimeSeriesView(origin="/wrench/torque", name="Torque (N m)"),
        rrb.TimeSeriesView(origin="/", contents=["/phase", "/success", "/task/**"], name="Phase, success"),
    )
    middle = rrb.Vertical(
        rrb.Spatial3DView(origin="/world", name="3D: EE path, contacts, scene, tool"),
        rrb.Tabs(
            rrb.TimeSeriesView(origin="/latent/error", name="Latent error (Fig. 8b)"),
            rrb.TimeSeriesView(
                origin="/latent", contents=["/latent/estimate", "/latent/true"], name="Estimate vs true e"
            ),
            rrb.TimeSeriesView(origin="/latent/z", name="Latent z"),
        ),
        row_shares=[3, 2],
    )
    tabs = [
        rrb.TimeSeriesView(origin="/plan", name="Plan vs executed"),
        rrb.TimeSeriesView(origin="/ee/position", name="EE position (m)"),
        rrb.TimeSeriesView(origin="/ee/rotation", name="EE rotation (rad)"),
        rrb.TimeSeriesView(origin="/ee/velocity", name="EE velocity"),
        rrb.TimeSeriesView(origin="/action", name="Action"),
    ]
    right_views: list[Any] = []
    if trace.images:
        right_views.append(rrb.Spatial2DView(origin="/camera", name="Camera"))
    right_views += [rrb.Tabs(*tabs), rrb.TextDocumentView(origin="/status", name="Summary")]
    right = rrb.Vertical(*right_views)
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[2, 3, 2]),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def _log_series_names(rec: Any, rr: Any, trace: Trace) -> None:
    n = schema.STATE_NAMES
    series = {
        "wrench/force": n[0:3],
        "wrench/torque": n[3:6],
        "ee/position": n[6:9],
        "ee/rotation": n[9:12],
        "ee/velocity/linear": n[12:15],
        "ee/velocity/angular": n[15:18],
        "action": schema.ACTION_NAMES,
        "phase": ("phase (0 exploration, 1 skill)",),
        "success": ("success",),
        **{f"task/{k}": (trace.task_labels.get(k, k),) for k in trace.task_series},
        "latent/estimate": tuple(f"{k} estimate" for k in schema.HIDDEN_NAMES),
        "latent/true": tuple(f"{k} true" for k in schema.HIDDEN_NAMES),
        "latent/error": ("position error (m)", "yaw error (rad)"),
        "plan/planned": tuple(f"{k} planned" for k in n[6:12]),
        "plan/executed": tuple(f"{k} executed target" for k in n[6:12]),
    }
    b = trace.belief
    absent = set()
    if trace.success is None and trace.episode_success is None:
        absent.add("success")
    if b is None or b.estimate is None:
        absent |= {"latent/estimate", "latent/true"}
    if trace.hidden_state is None:
        absent.add("latent/true")
    if trace.latent_error is None:
        absent.add("latent/error")
    if b is None or b.plan is None:
        absent |= {"plan/planned", "plan/executed"}
    for path, names in series.items():
        if path not in absent:  # only entities that get data, so the views and the entity tree stay clean
            rec.log(path, rr.SeriesLines(names=list(names)), static=True)
    if b is not None and b.latents.size:
        Z = b.latents.shape[1]
        rec.log("latent/z", rr.SeriesLines(names=[f"z{i}" for i in range(Z)]), static=True)


def _entity(name: str) -> str:
    """A MuJoCo name as one rerun path part ('panda/tool' -> 'panda_tool')."""
    return name.replace("/", "_")


def _xyzw(q: np.ndarray) -> list[float]:
    """MuJoCo (w, x, y, z) -> rerun (x, y, z, w)."""
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def _pose(rr: Any, pose: np.ndarray) -> Any:
    """A (7,) pose (position, quaternion w x y z) as a Transform3D."""
    return rr.Transform3D(translation=pose[:3].tolist(), quaternion=rr.Quaternion(xyzw=_xyzw(pose[3:])))


def _shape_archetype(rr: Any, shape: Any, color: tuple[int, int, int] | None, wire: bool) -> Any:
    """One geom (sim_envs.scene.Shape, in its body's frame) as a rerun archetype."""
    rgba = [int(255 * c) for c in shape.rgba] if color is None else [*color, 255]
    mode = rr.components.FillMode.MajorWireframe if wire else rr.components.FillMode.Solid
    quat = rr.Quaternion(xyzw=_xyzw(shape.quat))
    if shape.kind == "box":
        return rr.Boxes3D(
            half_sizes=[shape.size.tolist()], centers=[shape.pos.tolist()], quaternions=[quat], colors=[rgba],
            fill_mode=mode,
        )  # fmt: skip
    if shape.kind in ("capsule", "cylinder"):
        radius, half = float(shape.size[0]), float(shape.size[1])
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, shape.quat)
        base = shape.pos - half * R.reshape(3, 3)[:, 2]  # rerun's capsule starts at its translation
        return rr.Capsules3D(
            lengths=[2 * half], radii=[radius], translations=[base.tolist()], quaternions=[quat],
            colors=[rgba], fill_mode=mode,
        )  # fmt: skip
    if shape.kind == "sphere":
        r = float(shape.size[0])
        return rr.Ellipsoids3D(
            half_sizes=[[r, r, r]], centers=[shape.pos.tolist()], colors=[rgba], fill_mode=mode
        )
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, shape.quat)
    verts = shape.vertices @ R.reshape(3, 3).T + shape.pos  # (V, 3) in the body frame
    return rr.Mesh3D(vertex_positions=verts, triangle_indices=shape.faces, albedo_factor=rgba)


def _log_bodies(
    rec: Any, rr: Any, root: str, bodies: list[str], shapes: list[Any], color: Any = None, wire: bool = False
) -> None:
    """Static geometry of `bodies` under root/<body>/<geom>, in body frames (their poses come separately)."""
    for shape in shapes:
        if shape.body in bodies:
            path = f"{root}/{_entity(shape.body)}/{_entity(shape.name)}"
            rec.log(path, _shape_archetype(rr, shape, color, wire), static=True)


def _log_poses(
    rec: Any, rr: Any, root: str, bodies: list[str], poses: np.ndarray, static: bool = False
) -> None:
    """(n, 7) world poses of `bodies` as Transform3Ds of root/<body>."""
    for body, pose in zip(bodies, poses, strict=True):
        rec.log(f"{root}/{_entity(body)}", _pose(rr, pose), static=static)


def log_trace(rec: Any, trace: Trace) -> None:
    """Log `trace` to the recording stream `rec` (see docs/replay.md for the entity paths)."""
    rr, _ = import_rerun()
    T = len(trace)
    _log_series_names(rec, rr, trace)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    pos = trace.states[:, 6:9].astype(np.float64)  # (T, 3)
    sc = trace.scene
    if sc is not None:  # geometry read from the task's compiled model; poses per frame or static
        _log_bodies(rec, rr, "world/tool", sc.tool_bodies, sc.tool_shapes)
        if sc.true_poses is not None:
            _log_bodies(rec, rr, "world/scene/true", sc.bodies, sc.shapes)
            if len(sc.true_poses) == 1:
                _log_poses(rec, rr, "world/scene/true", sc.bodies, sc.true_poses[0], static=True)
        if sc.estimated_poses is not None:
            _log_bodies(rec, rr, "world/scene/estimated", sc.bodies, sc.shapes, ESTIMATE_COLOR, wire=True)
    b = trace.belief
    status = [f"# {trace.source}", "", f"- frames: {T} at {trace.fps} Hz"]
    n_e = int(np.count_nonzero(trace.phases == schema.PHASE_EXPLORATION))
    status.append(f"- exploration: {n_e} frames, skill: {T - n_e} frames")
    if trace.episode_success is not None:
        status.append(f"- success: {trace.episode_success}")
    status.append(f"- {trace.latent_status}")
    status += [f"- {note}" for note in trace.notes]
    rec.log("status", rr.TextDocument("\n".join(status), media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("latent/status", rr.TextDocument(trace.latent_status), static=True)

    latent_at = {} if b is None else {int(f): i for i, f in enumerate(b.frames)}
    error = trace.latent_error
    targets = trace.executed_targets  # (T, 6)
    for t in range(T):
        rec.set_time("frame_index", sequence=t)
        rec.set_time("timestamp", duration=t / trace.fps)
        s = trace.states[t].astype(np.float64)
        rec.log("wrench/force", rr.Scalars(s[0:3]))
        rec.log("wrench/torque", rr.Scalars(s[3:6]))
        rec.log("ee/position", rr.Scalars(s[6:9]))
        rec.log("ee/rotation", rr.Scalars(s[9:12]))
        rec.log("ee/velocity/linear", rr.Scalars(s[12:15]))
        rec.log("ee/velocity/angular", rr.Scalars(s[15:18]))
        rec.log("action", rr.Scalars(trace.actions[t].astype(np.float64)))
        skill = trace.phases[t] == schema.PHASE_SKILL
        rec.log("phase", rr.Scalars([float(trace.phases[t])]))
        if t == 0 or trace.phases[t] != trace.phases[t - 1]:
            label = "skill" if skill else "exploration"
            rec.log("events", rr.TextLog(f"{label} starts", level="INFO"))
        color = SKILL_COLOR if skill else EXPLORATION_COLOR
        rec.log(
            "world/ee",
            rr.Points3D(
                [pos[t]], colors=[color], radii=[0.008], labels=["skill" if skill else "exploration"]
            ),
        )
        strips = [pos[: min(t, n_e - 1) + 1]]
        if t >= n_e:
            strips.append(pos[n_e - 1 if n_e > 0 else 0 : t + 1])
        rec.log(
            "world/ee_path", rr.LineStrips3D(strips, colors=[EXPLORATION_COLOR, SKILL_COLOR][: len(strips)])
        )
        rec.log(
            "world/wrench/force",
            rr.Arrows3D(origins=[pos[t]], vectors=[s[0:3] * FORCE_ARROW_SCALE], colors=[(230, 50, 50)]),
        )
        if trace.contacts is not None:
            points, forces = trace.contacts[t]
            rec.log("world/contacts", rr.Points3D(points, colors=[(255, 230, 0)], radii=[0.005]))
            rec.log(
                "world/contacts/force",
                rr.Arrows3D(origins=points, vectors=forces * FORCE_ARROW_SCALE, colors=[(255, 230, 0)]),
            )
        if trace.success is not None:
            rec.log("success", rr.Scalars([float(trace.success[t])]))
        elif t == T - 1 and trace.episode_success is not None:
            rec.log("success", rr.Scalars([float(trace.episode_success)]))
        if t == T - 1 and trace.episode_success is not None:
            rec.log("events", rr.TextLog("success" if trace.episode_success else "failure", level="INFO"))
        for key, values in trace.task_series.items():
            rec.log(f"task/{key}", rr.Scalars([float(values[t])]))
        if sc is not None:
            _log_poses(rec, rr, "world/tool", sc.tool_bodies, sc.tool_poses[t])
            if sc.true_poses is not None and len(sc.true_poses) > 1:
                _log_poses(rec, rr, "world/scene/true", sc.bodies, sc.true_poses[t])
        if trace.images is not None:
            rec.log("camera/image", rr.Image(trace.images[t]))
        if b is not None and t in latent_at:
            i = latent_at[t]
            rec.log("latent/z", rr.Scalars(b.latents[i]))
            if b.estimate is not None:
                rec.log("latent/estimate", rr.Scalars(b.estimate[i]))
                if sc is not None and sc.estimated_poses is not None:
                    _log_poses(rec, rr, "world/scene/estimated", sc.bodies, sc.estimated_poses[i])
            if trace.hidden_state is not None and b.estimate is not None:
                rec.log("latent/true", rr.Scalars(trace.hidden_state.astype(np.float64)))
            if error is not None:
                rec.log("latent/error", rr.Scalars(error[i]))
        if b is not None and b.plan is not None and b.plan_frame >= 0:
            m = t - b.plan_frame
            if m == 0:
                rec.log("world/plan/planned", rr.LineStrips3D([b.plan[:, :3]], colors=[ESTIMATE_COLOR]))
            if 0 <= m < len(b.plan):
                rec.log("plan/planned", rr.Scalars(b.plan[m]))
                rec.log("plan/executed", rr.Scalars(targets[t]))
                rec.log("world/plan/executed", rr.LineStrips3D([targets[b.plan_frame : t + 1, :3]],
                                                               colors=[SKILL_COLOR]))  # fmt: skip


@dataclass
class Output:
    """Where the recording goes: a file, a spawned viewer, or a served (gRPC + web) viewer."""

    save: str | None = None
    spawn: bool = False
    serve: bool = False
    web_port: int | None = None


def send(trace: Trace, out: Output) -> Any:
    """Log `trace` to `out` with the default blueprint; returns the (flushed) recording stream."""
    rr, _ = import_rerun()
    rec = rr.RecordingStream(APP_ID)
    blueprint = make_blueprint(trace)
    uri = None
    if out.save:
        Path(out.save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(out.save, default_blueprint=blueprint)
    elif out.serve:
        uri = rec.serve_grpc(default_blueprint=blueprint)
    else:
        rec.spawn(default_blueprint=blueprint)
    log_trace(rec, trace)
    rec.flush()
    if uri is not None:
        rr.serve_web_viewer(web_port=out.web_port, open_browser=False, connect_to=uri)
        print(f"serving {uri} (native viewer: rerun {uri}); web viewer on port {out.web_port or 9090}")
    return rec

"""Replay one episode in the rerun viewer: what the robot felt, did and thought.

Sources (docs/replay.md has the full list of what is logged and where):
- a recorded episode of a LeRobot dataset (`--root`, `--episode`); with `--policy.path` too, the policy's
  online belief and plan are computed on the recorded exploration;
- a live rollout of a trained policy in a sim env (`--policy.path`, `--env`, `--seed`, `--render`).

    seq2seq-replay --root data/door_open --episode 3 --save ep3.rrd
    seq2seq-replay --root data/door_open --episode 3 --policy.path outputs/train/x/pretrained_model
    seq2seq-replay --policy.path .../pretrained_model --env door_open --seed 7 --render --spawn

Frame t is the observation before action t (as in the dataset, docs/dataset-format.md); every entity is
logged on the timelines `frame_index` (sequence) and `timestamp` (seconds from the episode start).

Letters: T frames in the episode, T_e exploration frames, M planned skill steps, Z latent size, K contacts.

The online latent z_t of a Seq2Seq-Oracle policy (oracle_weight > 0, Eq. 7) is trained towards the hidden
state e in the preprocessor's standardised units of `observation.hidden_state`; it is un-standardised with
that normaliser's statistics to (x m, y m, yaw rad) before it is compared with the true e (the paper's
Fig. 8b, for one episode). A plain Seq2Seq policy's z is an arbitrary code: it is logged, nothing is fitted
to it, and the latent error is reported as not meaningful.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.harness.checkpoints import LoadedPolicy, load_checkpoint
from lerobot_seq2seq.harness.tasks import task_of_dataset, task_spec
from sim_envs.robot import ROBOT_PREFIX, rotvec_to_mat
from sim_envs.scene import poses_of, shapes_of, subtree, tool_poses_from_tcp

APP_ID = "seq2seq_replay"
FORCE_ARROW_SCALE = 0.01  # m of arrow per N
EXPLORATION_COLOR = (60, 140, 255)
SKILL_COLOR = (255, 150, 40)
ESTIMATE_COLOR = (230, 70, 200)

RERUN_HINT = (
    "seq2seq-replay needs the rerun SDK, which is not installed: pip install 'rerun-sdk>=0.24,<0.34' "
    "(or pip install 'lerobot[viz]')."
)


# ── What is replayed ─────────────────────────────────────────────────────────────────────────────────────


@dataclass
class Belief:
    """What a policy thought during one episode."""

    latents: np.ndarray  # (T_e, Z) z_t after exploration step t, in the model's units
    frames: np.ndarray  # (T_e,) frame index of each z_t
    estimate: np.ndarray | None  # (T_e, 3) un-standardised (x m, y m, yaw rad); None unless oracle
    plan: np.ndarray | None  # (M, 6) planned target poses, world coordinates (start pose added)
    plan_frame: int  # frame of the first skill step (the plan's step 0)
    oracle: bool  # z is aligned with e (oracle_weight > 0)


@dataclass
class SceneTrack:
    """What the 3D view draws of the task's scene, read from its compiled model (sim_envs.scene): the task
    objects (`TaskSpec.scene_bodies`) at the true pose and at the policy's estimates, and the tool.

    Poses are (frames, bodies, 7): position + quaternion (w x y z), world frame. true_poses has one frame
    (static: a recording knows only e, the articulations are drawn at rest) or T (a live rollout: a door
    swings); estimated_poses has one frame per online estimate (T_e); tool_poses has T frames."""

    task: str
    bodies: list[str]
    shapes: list[Any]  # sim_envs.scene.Shape of the scene bodies
    tool_bodies: list[str]
    tool_shapes: list[Any]
    true_poses: np.ndarray | None  # (1 or T, n, 7); None without the true e
    tool_poses: np.ndarray  # (T, m, 7)
    estimated_poses: np.ndarray | None = None  # (T_e, n, 7)


@dataclass
class Trace:
    """One episode to replay. Frame t = observation before action t."""

    source: str
    fps: int
    states: np.ndarray  # (T, 18)
    actions: np.ndarray  # (T, 6)
    phases: np.ndarray  # (T,)
    hidden_state: np.ndarray | None = None  # (3,) true e = the task object's (x, y, yaw), if known
    success: np.ndarray | None = None  # (T,) is_success after action t (live rollouts)
    episode_success: bool | None = None  # the episode's outcome
    task_series: dict[str, np.ndarray] = field(
        default_factory=dict
    )  # (T,) task metrics after action t (live)
    task_labels: dict[str, str] = field(default_factory=dict)  # their labels with units, for the plots
    contacts: list[tuple[np.ndarray, np.ndarray]] | None = None  # per frame (K, 3) points, (K, 3) N
    scene: SceneTrack | None = None  # the sim scene and tool to draw (when the task is known)
    images: list[np.ndarray] | None = None  # per frame (H, W, 3) uint8
    belief: Belief | None = None
    latent_status: str = ""
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.states.shape[0])

    @property
    def start_pose(self) -> np.ndarray:
        """The episode's first EE pose (6,): the origin of the targets and via-points."""
        return self.states[0, schema.POSE_SLICE].astype(np.float64)

    @property
    def executed_targets(self) -> np.ndarray:
        """(T, 6) impedance target after action t: start pose + cumsum(a) (docs/dataset-format.md)."""
        return self.start_pose + schema.viapoints_from_actions(self.actions).astype(np.float64)

    @property
    def latent_error(self) -> np.ndarray | None:
        """(T_e, 2) online error of the estimate: |xy - xy_true| (m), |yaw - yaw_true| (rad); or None."""
        b = self.belief
        if b is None or b.estimate is None or self.hidden_state is None:
            return None
        diff = b.estimate - self.hidden_state.astype(np.float64)  # (T_e, 3)
        yaw = np.abs((diff[:, 2] + np.pi) % (2 * np.pi) - np.pi)  # (T_e,) wrapped to [0, pi]
        return np.stack([np.linalg.norm(diff[:, :2], axis=1), yaw], axis=1)


def latent_status(trace: Trace) -> str:
    """One sentence on whether the latent error of `trace` can be shown, and why not."""
    b = trace.belief
    if b is None:
        return (
            "latent error unavailable: no policy estimates the hidden state "
            "(pass --policy.path to see a policy's belief)"
        )
    if not b.oracle:
        return (
            "latent error not meaningful: the policy was trained without the oracle term "
            "(oracle_weight = 0), so its latent z is an arbitrary code; z is logged under latent/z as is"
        )
    if b.estimate is None:
        return (
            "latent error unavailable: the policy's preprocessor has no statistics for "
            f"{schema.HIDDEN_STATE} to un-standardise z with"
        )
    if trace.hidden_state is None:
        return (
            f"latent error unavailable: the episode has no hidden-state label ({schema.HIDDEN_STATE}); "
            "the estimate is logged under latent/estimate"
        )
    err = trace.latent_error
    assert err is not None
    return (
        f"latent error after the last exploration step: {err[-1, 0] * 100:.1f} cm, "
        f"{np.rad2deg(err[-1, 1]):.1f} deg"
    )


# ── Sources ──────────────────────────────────────────────────────────────────────────────────────────────


def _standardised_states(lp: LoadedPolicy, states: np.ndarray) -> Any:
    """(N, 18) raw -> (N, 18) standardised tensor, through the policy's own preprocessor."""
    import torch  # seconds to import: after parsing, once a policy is loaded (--help stays fast)

    out = lp.pre({schema.OBS_STATE: torch.as_tensor(states, dtype=torch.float32)})
    return out[schema.OBS_STATE]


def belief_on_recording(lp: LoadedPolicy, trace: Trace) -> Belief | None:
    """The policy's online belief and plan on a recorded exploration (the recorded actions, not its bank)."""
    import torch  # seconds to import: after parsing, once a policy is loaded (--help stays fast)

    policy = lp.policy
    if not hasattr(policy, "model") or not hasattr(policy.model, "encode"):
        trace.notes.append(f"policy type {policy.name!r} has no online latent: no belief is logged")
        return None
    n_explore = int(np.count_nonzero(trace.phases == schema.PHASE_EXPLORATION))
    T_e = min(n_explore, int(policy.config.max_exploration_steps))
    if T_e < n_explore:
        trace.notes.append(
            f"the recorded exploration has {n_explore} steps, the policy reads at most {T_e}: the belief "
            f"uses the first {T_e}"
        )
    device = next(policy.parameters()).device
    obs = _standardised_states(lp, trace.states[:T_e]).to(device)[None]  # (1, T_e, 18)
    act = torch.as_tensor(trace.actions[:T_e], dtype=torch.float32, device=device)[None]  # (1, T_e, 6)
    with torch.no_grad():
        z = torch.cat(
            [policy.model.encode(obs[:, : k + 1], act[:, : k + 1])[:, -1] for k in range(T_e)]
        )  # (T_e, Z) online: z_k sees steps 0..k only
        viapoints, lengths = policy.plan_from_exploration(obs, act, torch.tensor([T_e], device=device))
    latents = z.cpu().numpy().astype(np.float64)
    plan = trace.start_pose + viapoints[0, : int(lengths[0])].cpu().numpy().astype(np.float64)  # (M, 6)
    return Belief(
        latents=latents,
        frames=np.arange(T_e),
        estimate=lp.unstandardise(latents) if lp.oracle else None,
        plan=plan,
        plan_frame=n_explore,
        oracle=lp.oracle,
    )


class SceneModel:
    """A scratch env of a task, to read its geometry and to place its objects at any pose."""

    def __init__(self, spec: Any) -> None:
        self.spec = spec
        self.env: Any = spec.make_env().unwrapped
        self.env.reset(seed=0)
        m = self.env.model
        self.bodies = list(spec.scene_bodies)
        self.shapes = shapes_of(m, self.bodies)
        self.tool_body, self.tcp_site = ROBOT_PREFIX + "tool", ROBOT_PREFIX + "tcp"
        self.tool_bodies = subtree(m, self.tool_body)
        self.tool_shapes = shapes_of(m, self.tool_bodies, colliding=True)

    def object_poses(self, hidden: np.ndarray) -> np.ndarray:
        """(n, 7) scene body poses with the objects at `hidden`, articulations at rest."""
        self.env.place_objects(hidden)
        return poses_of(self.env.model, self.env.data, self.bodies)

    def tool_poses(self, states: np.ndarray) -> np.ndarray:
        """(T, m, 7) tool poses from the EE poses of (T, 18) states (position + rotation vector wrt R_ref)."""
        m, R_ref = self.env.model, self.env.R_ref
        return np.stack(
            [
                tool_poses_from_tcp(m, self.tool_body, self.tcp_site, s[6:9], R_ref @ rotvec_to_mat(s[9:12]))
                for s in np.asarray(states, dtype=np.float64)
            ]
        )

    def track(self, trace: Trace, true_poses: np.ndarray | None = None) -> SceneTrack:
        """The scene of `trace`: the true objects (given, per frame, or placed at trace.hidden_state), the
        estimated ones (placed at the belief's estimates) and the tool (from the EE poses)."""
        if true_poses is None and trace.hidden_state is not None:
            true_poses = self.object_poses(trace.hidden_state)[None]  # (1, n, 7)
        b = trace.belief
        estimated = None
        if b is not None and b.estimate is not None and len(b.estimate):
            estimated = np.stack([self.object_poses(e) for e in b.estimate])  # (T_e, n, 7)
        return SceneTrack(
            task=self.spec.name,
            bodies=self.bodies,
            shapes=self.shapes,
            tool_bodies=self.tool_bodies,
            tool_shapes=self.tool_shapes,
            true_poses=true_poses,
            tool_poses=self.tool_poses(trace.states),
            estimated_poses=estimated,
        )


def trace_from_dataset(root: str | Path, episode: int, policy: LoadedPolicy | None = None) -> Trace:
    """A recorded episode; with `policy`, its belief and plan on the recorded exploration."""
    from dataset_tools.reader import load_info, read_episodes  # pandas (~0.5 s): not for --help

    info = load_info(root)
    n = int(info.get("total_episodes", 0))
    if not 0 <= episode < n:
        raise ValueError(f"--episode={episode} is out of range: {root} has episodes 0..{n - 1}")
    ep = read_episodes(root, [episode])[0]
    trace = Trace(
        source=f"{Path(root).name} episode {episode} ({ep.source})",
        fps=int(info.get("fps", schema.DEFAULT_FPS)),
        states=np.asarray(ep.states, dtype=np.float32),
        actions=np.asarray(ep.actions, dtype=np.float32),
        phases=np.asarray(ep.phases, dtype=np.float32).reshape(-1),
        hidden_state=None if ep.hidden_state is None else np.asarray(ep.hidden_state, dtype=np.float32),
        episode_success=bool(ep.success),
    )
    trace.notes.append("a recorded episode knows only the wrench: its force is drawn at the EE position")
    if policy is not None:
        trace.belief = belief_on_recording(policy, trace)
    spec = task_of_dataset(root)
    if spec is None:
        trace.notes.append("the dataset is not from a sim task: no scene geometry is drawn")
    else:
        trace.scene = SceneModel(spec).track(trace)
    trace.latent_status = latent_status(trace)
    return trace


def contacts_world(model: Any, data: Any, robot_root: int) -> tuple[np.ndarray, np.ndarray]:
    """Contact points (K, 3) and the contact forces on the robot (K, 3) N, world frame.

    `robot_root` is the MuJoCo root body id of the robot (`model.body_rootid` of any of its bodies)."""
    points, forces = [], []
    f6 = np.zeros(6)
    for i in range(int(data.ncon)):
        c = data.contact[i]
        mujoco.mj_contactForce(model, data, i, f6)
        # f6[:3] is in the contact frame (rows of c.frame: normal, tangents); it is the force geom1
        # exerts on geom2 (normal from geom1 to geom2). Show the force acting on the robot.
        f = c.frame.reshape(3, 3).T @ f6[:3]  # (3,) world
        if model.body_rootid[model.geom_bodyid[c.geom1]] == robot_root:
            f = -f
        points.append(np.array(c.pos, dtype=np.float64))
        forces.append(f)
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.stack(points), np.stack(forces)


def trace_from_rollout(
    lp: LoadedPolicy,
    env: str = "door_open",
    seed: int = 0,
    render: bool = False,
    max_steps: int | None = None,
) -> Trace:
    """Roll the policy out in a task's sim env (obs_type="state", `env`: a task name or gym id of the
    registry) and record everything it felt and thought."""
    import torch  # seconds to import: after parsing, once a policy is loaded (--help stays fast)

    spec = task_spec(env)
    kwargs: dict[str, Any] = {"render_mode": "rgb_array"} if render else {}
    if max_steps is not None:
        kwargs["max_episode_steps"] = max_steps
    genv = spec.make_env(**kwargs)
    u: Any = genv.unwrapped
    robot_root = int(u.model.body_rootid[u.model.site_bodyid[u.model.site(ROBOT_PREFIX + "tcp").id]])
    scene_model = SceneModel(spec)
    metric_keys = list(dict.fromkeys(m.key for m in spec.metrics))
    series: dict[str, list[float]] = {k: [] for k in metric_keys}
    object_poses: list[np.ndarray] = []
    policy = lp.policy
    policy.reset()
    states: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    phases: list[float] = []
    success: list[bool] = []
    contacts: list[tuple[np.ndarray, np.ndarray]] = []
    images: list[np.ndarray] = []
    obs, info = genv.reset(seed=seed)
    plan_frame, plan = -1, None
    latents: list[np.ndarray] = []
    done = False
    while not done:
        t = len(states)
        states.append(np.asarray(obs, dtype=np.float32).copy())
        contacts.append(contacts_world(u.model, u.data, robot_root))
        object_poses.append(poses_of(u.model, u.data, scene_model.bodies))
        if render:
            images.append(np.asarray(genv.render()))
        n_latents = len(getattr(policy, "online_latents", []))
        batch = lp.pre({schema.OBS_STATE: torch.as_tensor(obs, dtype=torch.float32)[None]})
        with torch.no_grad():
            action = lp.post(policy.select_action(batch))  # (1, 6)
        online = getattr(policy, "online_latents", [])
        exploring = len(online) > n_latents
        if exploring:
            latents.append(online[-1][0].detach().cpu().numpy().astype(np.float64))
        elif plan is None and getattr(policy, "planned_viapoints", None) is not None:
            plan_frame = t
            length = int(policy.planned_lengths[0])
            plan = np.asarray(policy.planned_viapoints[0, :length].cpu().numpy(), dtype=np.float64)
        homed = getattr(policy, "homing_steps", None)  # Seq2Seq: steps spent homing, before it explores
        homing = homed is not None and int(homed[0]) > t
        phases.append(schema.PHASE_EXPLORATION if exploring or homing else schema.PHASE_SKILL)
        a = action[0].detach().cpu().numpy().astype(np.float32)
        obs, _, terminated, truncated, info = genv.step(a)
        actions.append(np.asarray(info.get("applied_action", a), dtype=np.float32))
        success.append(bool(info["is_success"]))
        for k in metric_keys:
            series[k].append(float(info[k]))
        done = bool(terminated or truncated)
    genv.close()
    trace = Trace(
        source=f"{type(policy).__name__} in {spec.gym_id}, seed {seed}",
        fps=round(1.0 / float(getattr(u, "control_dt", 1.0 / schema.DEFAULT_FPS))),
        states=np.stack(states),
        actions=np.stack(actions),
        phases=np.asarray(phases, dtype=np.float32),
        hidden_state=np.asarray(info["hidden_state"], dtype=np.float32),
        success=np.asarray(success),
        episode_success=bool(any(success)),
        task_series={k: np.asarray(v, dtype=np.float32) for k, v in series.items()},
        task_labels={m.key: f"{m.label} ({m.unit})" if m.unit else m.label for m in spec.metrics},
        contacts=contacts,
        images=images or None,
    )
    if hasattr(policy, "online_latents"):
        z = np.stack(latents) if latents else np.zeros((0, 0))
        trace.belief = Belief(
            latents=z,
            frames=np.flatnonzero(trace.phases == schema.PHASE_EXPLORATION),
            estimate=lp.unstandardise(z) if lp.oracle and len(z) else None,
            plan=None if plan is None else trace.start_pose + plan,
            plan_frame=plan_frame,
            oracle=lp.oracle,
        )
    else:
        trace.notes.append(f"policy type {policy.name!r} has no online latent: no belief is logged")
    if plan is None and trace.belief is not None:
        trace.notes.append("the episode ended before the policy planned its skill: no plan is logged")
    # The objects as they were before each frame's action (a door swings open); the tool from the EE poses.
    trace.scene = scene_model.track(trace, true_poses=np.stack(object_poses))
    trace.latent_status = latent_status(trace)
    return trace


# ── Logging ──────────────────────────────────────────────────────────────────────────────────────────────


def import_rerun() -> tuple[Any, Any]:
    """rerun and rerun.blueprint, imported only when needed, with an install hint if missing."""
    try:
        import rerun as rr
        import rerun.blueprint as rrb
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


# ── Command line ─────────────────────────────────────────────────────────────────────────────────────────


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="seq2seq-replay",
        description="Replay an episode (recorded or a live policy rollout) in the rerun viewer: wrench "
        "traces, EE path, contacts, the plan against the execution and the online hidden-state estimate.",
    )
    src = p.add_argument_group(
        "source: a recorded episode (--root) or a live rollout (--policy.path + --env)"
    )
    src.add_argument("--root", type=Path, help="LeRobot dataset folder to replay an episode of")
    src.add_argument("--episode", type=int, default=0, help="episode index in --root (default 0)")
    src.add_argument(
        "--policy.path",
        dest="policy_path",
        type=Path,
        help="saved policy (pretrained_model folder): rolled out live, or with --root, its belief and plan "
        "on the recorded exploration",
    )
    src.add_argument(
        "--device", "--policy.device", dest="policy_device", default="cpu", help="torch device (default cpu)"
    )
    src.add_argument(
        "--env", default="door_open", help="task of a live rollout (door_open, snap_on, ...) or its gym id"
    )
    src.add_argument("--seed", type=int, default=0, help="env reset seed of the live rollout (default 0)")
    src.add_argument("--max-steps", type=int, default=None, help="step limit of the live rollout")
    src.add_argument("--render", action="store_true", help="log camera frames of the live rollout")
    out = p.add_argument_group("output (default: spawn a viewer)")
    ex = out.add_mutually_exclusive_group()
    ex.add_argument("--save", metavar="OUT.rrd", help="write the recording to this .rrd file")
    ex.add_argument("--spawn", action="store_true", help="spawn a native rerun viewer")
    ex.add_argument("--serve", action="store_true", help="serve over gRPC and a web viewer, until Ctrl-C")
    out.add_argument("--web-port", type=int, default=None, help="web viewer port for --serve")
    args = p.parse_args(argv)
    if args.root is None and args.policy_path is None:
        p.error(
            "give a source: --root DATASET [--episode N], or --policy.path MODEL [--env door_open --seed S]"
        )
    if args.render and args.root is not None:
        p.error("--render only applies to a live rollout (no --root): recorded episodes have no camera here")
    if not has_display() and not (args.save or args.serve):
        if args.spawn:
            p.error(
                "--spawn needs a display (DISPLAY / WAYLAND_DISPLAY unset): pass --save OUT.rrd or --serve"
            )
        args.save = str(default_save_path(args))
        print(
            f"seq2seq-replay: no display (DISPLAY / WAYLAND_DISPLAY unset): writing the recording to "
            f"{args.save} "
            f"instead of spawning a viewer; open it with `rerun {args.save}` where there is a display",
            file=sys.stderr,
        )
    return args


def has_display() -> bool:
    """Whether a native viewer can open here: always on macOS and Windows, with X11 or Wayland on Linux."""
    return not sys.platform.startswith("linux") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def default_save_path(args: argparse.Namespace) -> Path:
    """Where a recording goes when no viewer can open: outputs/replay/<dataset>_ep<N>.rrd for a recorded
    episode, outputs/replay/<env>_seed<S>.rrd for a live rollout."""
    name = f"{args.root.name}_ep{args.episode}" if args.root is not None else f"{args.env}_seed{args.seed}"
    return Path("outputs") / "replay" / f"{name}.rrd"


def replay(args: argparse.Namespace) -> Trace:
    """Build the trace the arguments describe and send it; returns the trace."""
    import_rerun()  # fail early, before loading a policy or running a sim
    lp = load_checkpoint(args.policy_path, args.policy_device) if args.policy_path is not None else None
    if args.root is not None:
        trace = trace_from_dataset(args.root, args.episode, lp)
    else:
        assert lp is not None
        trace = trace_from_rollout(lp, args.env, args.seed, args.render, args.max_steps)
    send(trace, Output(save=args.save, spawn=args.spawn, serve=args.serve, web_port=args.web_port))
    return trace


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        trace = replay(args)
    except (ImportError, FileNotFoundError, ValueError) as exc:
        print(f"seq2seq-replay: {exc}", file=sys.stderr)
        return 1
    n_e = int(np.count_nonzero(trace.phases == schema.PHASE_EXPLORATION))
    print(f"{trace.source}: {len(trace)} frames ({n_e} exploration), success={trace.episode_success}")
    print(trace.latent_status)
    for note in trace.notes:
        print(f"note: {note}")
    if args.save:
        print(f"saved {args.save}")
    if args.serve:
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())

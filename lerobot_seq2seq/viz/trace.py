"""One episode to replay: what the robot felt and did (`Trace`), what a policy thought (`Belief`) and the
task's scene with the tool (`SceneTrack`, read and placed by `SceneModel`), from a recorded episode of a
LeRobot dataset (`trace_from_dataset`; with a policy, its online belief and plan on the recorded exploration,
`belief_on_recording`) or from a live rollout of a policy in a sim env (`trace_from_rollout`, its contacts
from `contacts_world`). How it is drawn is `lerobot_seq2seq.viz.rerun_log`'s.

Frame t is the observation before action t (as in the dataset, docs/dataset-format.md).

Letters: T frames in the episode, T_e exploration frames, M planned skill steps, Z latent size, K contacts.

The online latent z_t of a Seq2Seq-Oracle policy (oracle_weight > 0, Eq. 7) is trained towards the hidden
state e in the preprocessor's standardised units of `observation.hidden_state`; it is un-standardised with
that normaliser's statistics to (x m, y m, yaw rad) before it is compared with the true e (the paper's
Fig. 8b, for one episode). A plain Seq2Seq policy's z is an arbitrary code: it is logged, nothing is fitted
to it, and the latent error is reported as not meaningful.

torch is imported where a policy runs (seconds: after the command has parsed its arguments, so that
`--help` stays fast), the dataset reader (pandas) where a recording is read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.harness.checkpoints import LoadedPolicy
from lerobot_seq2seq.harness.tasks import task_of_dataset, task_spec
from sim_envs.robot import ROBOT_PREFIX, rotvec_to_mat
from sim_envs.scene import poses_of, shapes_of, subtree, tool_poses_from_tcp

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
    import torch  # noqa: PLC0415  seconds to import: once a policy is loaded (--help stays fast)

    out = lp.pre({schema.OBS_STATE: torch.as_tensor(states, dtype=torch.float32)})
    return out[schema.OBS_STATE]


def belief_on_recording(lp: LoadedPolicy, trace: Trace) -> Belief | None:
    """The policy's online belief and plan on a recorded exploration (the recorded actions, not its bank)."""
    import torch  # noqa: PLC0415  seconds to import: once a policy is loaded (--help stays fast)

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
    from dataset_tools.reader import load_info, read_episodes  # noqa: PLC0415  pandas: not for --help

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
    import torch  # noqa: PLC0415  seconds to import: once a policy is loaded (--help stays fast)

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

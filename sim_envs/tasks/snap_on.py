"""Snap-on task: mount a socket onto a hidden DIN rail by touch. Geometry, reset distribution, success; the
physics lives in base_env/robot, the scene in assets/snap_on_scene.xml, the experts in experts/snap_on.py."""

from __future__ import annotations

import math
from typing import Any, Final

import mujoco
import numpy as np

from sim_envs.base_env import ImpedanceEnv
from sim_envs.robot import (
    ASSETS_DIR,
    PROBE_FROM,
    PROBE_RADIUS,
    PROBE_TIP,
    ROBOT_PREFIX,
    Tool,
    build_panda_spec,
)
from sim_envs.tasks.registry import Metric, TaskSpec

SCENE_XML: Final = ASSETS_DIR / "snap_on_scene.xml"
TABLE_Z: Final = 0.15  # m, table top (the rail frame's origin height)

# Hidden state e = (x, y, yaw) of the rail frame in the world (m, m, rad), drawn uniformly per episode.
NOMINAL_RAIL: Final = np.array([0.50, 0.0, 0.0])
HIDDEN_HALF_RANGE: Final = np.array([0.015, 0.02, np.deg2rad(8.0)])
HIDDEN_LOW: Final = (NOMINAL_RAIL - HIDDEN_HALF_RANGE).astype(np.float32)
HIDDEN_HIGH: Final = (NOMINAL_RAIL + HIDDEN_HALF_RANGE).astype(np.float32)

# Rail profile in the rail frame (m), mirrors assets/snap_on_scene.xml (a test checks it against the model).
RAIL_TOP: Final = 0.0075  # top of the lips
LIP_BOTTOM: Final = 0.0065
LIP_EDGE: Final = 0.0175  # |x| of the lips' outer edges (35 mm across)
NEIGHBOUR_FACE_Y: Final = -0.0185  # +y face of the already-mounted neighbour device

# Socket, in the socket frame S: origin at the centre of its base (the tcp), x across the rail (+x: hook),
# y along the rail, z up out of the base. Tool frame = (x, -y, PROBE_TIP - z) (the tool's z points down).
SOCKET_HALF: Final = (0.0225, 0.018, 0.0125)  # body, m
SOCKET_MASS: Final = 0.25  # kg, socket + holder
HOOK_WALL_X: Final = 0.0178  # |x| of the inner faces of the hook and latch walls (0.3 mm outside the lips)
TOOTH_TIP_X: Final = 0.0162  # |x| of the teeth's tips (1.3 mm under the lips)
HOOK_TOOTH_TOP: Final = -0.0013  # z of the hook tooth's top (0.2 mm below the lip when seated)
HOOK_DEPTH: Final = 0.0022  # m, how far the hook reaches below the socket's base
LATCH_TRAVEL: Final = 0.003  # m, latch slide range (outward deflection)
LATCH_STIFFNESS: Final = 3000.0  # N/m
LATCH_PRELOAD: Final = 0.002  # m of spring compression at rest (6 N against its stop)
LATCH_DAMPING: Final = 2.0  # N s/m
LATCH_MASS: Final = 0.01  # kg
LATCH_ARMATURE: Final = 0.1  # kg

# Success (EN 60715 mounting: the paper's precision, < 5 mm and < 1 degree).
MAX_POS_ERROR: Final = 0.005  # m, socket centre vs slot centre, in the rail plane
MAX_YAW_ERROR: Final = np.deg2rad(1.0)  # rad
LATCH_CLOSED: Final = 0.0004  # m, latch deflection below which it counts as closed
MAX_SEATED_X: Final = 0.001  # m, |x| of the socket centre across the rail: both teeth >= 0.3 mm under a lip
# A tooth pulled up against its lip's underside is still under it (its catch point then sits at the
# underside, within the contact's ~0.1 mm penetration); one resting on top of the lip is >= 1 mm above it.
CATCH_TOLERANCE: Final = 0.0003  # m
# Dense reward (reward_type="dense", the RL baselines), see the docstring.
DENSE_POS_SCALE: Final = 0.05  # m, distance to the mounted pose at which the position term saturates
DENSE_YAW_SCALE: Final = np.deg2rad(10.0)  # rad, yaw error at which the alignment term saturates
VERSION: Final = "v0"


def _tool_frame(x: float, y: float, z: float) -> list[float]:
    """Socket frame S -> tool frame (the tool's y and z axes point the other way)."""
    return [x, -y, PROBE_TIP - z]


def _add_socket(spec: mujoco.MjSpec, tool: Any) -> None:
    """The socket held by the tool: holder rod (visual), body, a fixed hook (+x) and a spring latch (-x)."""
    solid = {"contype": 2, "conaffinity": 2, "condim": 3, "friction": [0.2, 0.005, 0.0001], "mass": 0}
    box = mujoco.mjtGeom.mjGEOM_BOX
    hx, hy, hz = SOCKET_HALF
    tool.add_geom(
        name="holder",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, 0, PROBE_FROM, 0, 0, PROBE_TIP - 2 * hz],
        size=[PROBE_RADIUS, 0, 0],
        rgba=[0.3, 0.3, 0.32, 1],
        contype=0,
        conaffinity=0,
        mass=0,
    )
    tool.add_geom(
        name="socket",
        type=box,
        pos=_tool_frame(0, 0, hz),
        size=[hx, hy, hz],
        rgba=[0.9, 0.55, 0.1, 1],
        **solid,
    )
    wall_h = HOOK_DEPTH
    tool.add_geom(
        name="hook_wall",
        type=box,
        pos=_tool_frame(HOOK_WALL_X + 0.00085, 0, -wall_h / 2),
        size=[0.00085, hy, wall_h / 2],
        rgba=[0.2, 0.2, 0.2, 1],
        **solid,
    )
    tooth_h = wall_h + HOOK_TOOTH_TOP  # 0.9 mm thick
    tool.add_geom(
        name="hook_tooth",
        type=box,
        pos=_tool_frame((HOOK_WALL_X + TOOTH_TIP_X) / 2, 0, HOOK_TOOTH_TOP - tooth_h / 2),
        size=[(HOOK_WALL_X - TOOTH_TIP_X) / 2, hy, tooth_h / 2],
        rgba=[0.2, 0.2, 0.2, 1],
        **solid,
    )
    # `hook_catch` / `latch_catch`: the point of each tooth's top that sits under its lip's edge when mounted
    # (success reads their heights: a tooth is under its lip when that point is below the lip's underside).
    tool.add_site(name="hook_catch", pos=_tool_frame(LIP_EDGE, 0, HOOK_TOOTH_TOP), size=[0.001, 0, 0])

    # The latch: a body on a slide joint along -x (outward), preloaded against its stop at q = 0. Its tooth's
    # bottom is a 45-degree chamfer (pressing it down onto a lip pushes the latch out); its top slopes down
    # ~20 degrees towards the tip, so pulling the socket off cams the latch open only against the spring:
    # the holding force is finite (tests/envs/test_snap_on.py measures it).
    latch = tool.add_body(name="latch", pos=_tool_frame(-HOOK_WALL_X, 0, 0))
    latch.mass = LATCH_MASS
    latch.ipos = [0, 0, 0.0018]
    latch.inertia = [1e-6, 1e-6, 1e-6]
    latch.explicitinertial = 1
    joint = latch.add_joint(name="latch", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-1, 0, 0])
    joint.range = [0.0, LATCH_TRAVEL]
    joint.limited = 1
    joint.stiffness = [LATCH_STIFFNESS, 0.0, 0.0]
    joint.springref = -LATCH_PRELOAD
    joint.damping = [LATCH_DAMPING, 0.0, 0.0]
    joint.solref_limit = [0.004, 1.0]  # a stiff stop: the default (0.02 s) lets the preload sink 3 mm into it
    # The slide's reflected inertia (a stand-in for the latch's spring and lever): MuJoCo's soft constraints
    # scale with the effective mass, and a 10 g latch alone would sink 0.5 mm into its stop and into the lip.
    joint.armature = LATCH_ARMATURE
    d = HOOK_WALL_X - TOOTH_TIP_X  # 1.6 mm
    # Tooth profile (x inward from the wall, z of S), extruded along the rail: top at the wall, top at the
    # tip, tip bottom, chamfer bottom at the wall. Latch body frame = tool frame shifted: (x, y, -z_S).
    profile = [(0.0, -0.0012), (d, -0.0018), (d, -0.0020), (0.0, -0.0036)]
    verts = [v for px, pz in profile for py in (-hy, hy) for v in (px, py, -pz)]
    spec.add_mesh(name="latch_tooth", uservert=verts)
    tool_rgba = [0.15, 0.15, 0.15, 1]
    mesh = mujoco.mjtGeom.mjGEOM_MESH
    latch.add_geom(name="latch_tooth", type=mesh, meshname="latch_tooth", rgba=tool_rgba, **solid)
    latch.add_geom(
        name="latch_wall", type=box, pos=[-0.00085, 0, 0.0018], size=[0.00085, hy, 0.0018], rgba=tool_rgba,
        **solid,
    )  # fmt: skip
    catch = HOOK_WALL_X - LIP_EDGE  # 0.3 mm in from the wall
    top = profile[0][1] + (profile[1][1] - profile[0][1]) * catch / d  # the sloped top there, -1.31 mm
    latch.add_site(name="latch_catch", pos=[catch, 0, -top], size=[0.001, 0, 0])


SOCKET_TOOL: Final = Tool(
    mass=SOCKET_MASS, com=(0.0, 0.0, 0.20), inertia=(1.5e-3, 1.5e-3, 2e-4), tcp=PROBE_TIP, build=_add_socket
)


def rail_to_world(hidden: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Points in the rail frame (..., 3) -> world, for rail pose hidden = (x, y, yaw)."""
    x, y, yaw = (float(v) for v in hidden)
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.asarray(local, dtype=np.float64)
    out = local.copy()
    out[..., 0] = x + c * local[..., 0] - s * local[..., 1]
    out[..., 1] = y + s * local[..., 0] + c * local[..., 1]
    out[..., 2] = TABLE_Z + local[..., 2]
    return out


def world_to_rail(hidden: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Inverse of `rail_to_world`."""
    x, y, yaw = (float(v) for v in hidden)
    c, s = np.cos(yaw), np.sin(yaw)
    w = np.asarray(world, dtype=np.float64)
    dx, dy = w[..., 0] - x, w[..., 1] - y
    out = w.copy()
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    out[..., 2] = w[..., 2] - TABLE_Z
    return out


def wrap_angle(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class SnapOnEnv(ImpedanceEnv):
    """Seq2Seq/SnapOn-v0: a Panda mounts a socket onto a DIN rail whose pose it can only feel.

    The robot, controller, rates, observation (18-D) and action (6-D) are the door task's (`DoorOpenEnv`
    documents them; base_env.py implements them); only the tool, the scene and success differ.

    Tool: a socket (45 x 36 x 25 mm, x across the rail, y along it; `SOCKET_TOOL`) held rigidly below the
    wrist F/T sensor, base down, the tcp at the centre of its base. Under its base: a fixed hook on the +x
    side and a spring latch on the -x side (a slide joint along -x: stiffness 3,000 N/m, preloaded 6 N
    against its stop, 3 mm travel, 2 N s/m), each with a tooth that reaches 1.3 mm under a lip when
    mounted. The latch tooth's 45-degree bottom chamfer is pushed out by the lip when the socket is
    pressed onto the rail; past the lip it snaps back under it, which shows in the wrench. Its top slopes
    ~20 degrees, so a strong enough pull cams it open again: the holding force is finite (~115 N measured,
    tests/envs/test_snap_on.py); the robot's impedance spring pulls at most 15 N.

    Scene (assets/snap_on_scene.xml): a table (top z = 0.15 m) carrying a 35 mm top-hat DIN rail (EN 60715,
    7.5 mm high, 1 mm lips) and an already-mounted neighbour device; the free slot beside it is where the
    socket goes.

    Reset distribution: hidden state e = (x, y, yaw) of the rail frame (origin on the table below the slot
    centre; x across the rail towards the far lip, y along it; yaw 0: the rail runs along world y), uniform in

    | component | range              | unit |
    |-----------|--------------------|------|
    | x         | [0.485, 0.515]     | m    |
    | y         | [-0.02, 0.02]      | m    |
    | yaw       | [-8, 8]            | deg  |

    (`HIDDEN_LOW`, `HIDDEN_HIGH`); the robot always starts at the same pose (socket base at (0.40, 0, 0.33) m,
    level). e is in info["hidden_state"], never in the observation.

    Success (`is_success`, terminates the episode; reward 1.0 on that step, else 0):

    | condition     | definition                                                                         |
    |---------------|------------------------------------------------------------------------------------|
    | latched       | latch deflection < 0.4 mm; both teeth under their lips (the point of each tooth's  |
    |               | top below the lip's edge is at most 0.3 mm above the lip's underside: a tooth      |
    |               | pulled against it is latched, one on top of the lip is >= 1 mm above); socket      |
    |               | centre within 1 mm of the rail's centre line (x): each tooth >= 0.3 mm under a lip |
    | position      | socket centre within 5 mm of the slot centre, in the rail plane                    |
    | yaw           | socket yaw within 1 deg of the rail's                                               |

    A socket forced on crooked (latched but turned) or jammed (not seated) is a failure.

    Reward: `reward_type="sparse"` (default): as above. `reward_type="dense"` (for the RL baselines,
    lerobot_seq2seq/baselines): r = sparse + shaping, shaping in [-1, 0] (`_dense_reward`), and
    -(1 + steps left) more on a simulation blow-up (base_env):

    | term     | definition                                                                        | weight |
    |----------|-----------------------------------------------------------------------------------|--------|
    | position | min(sqrt(pos_error^2 + seat_height^2) / 5 cm, 1): socket centre to the mounted    | -0.5   |
    |          | pose (slot centre, base on the rail top)                                          |        |
    | yaw      | min(|yaw_error| / 10 deg, 1)                                                      | -0.25  |
    | latch    | 0 when `latched`, else 1 (the latch bonus)                                        | -0.25  |

    info: is_success, latched (bool), pos_error (m), yaw_error (rad, signed), latch_deflection (m),
    seat_height (m, socket base above the rail top), contact_force (|f_ext|, N), hidden_state (3,) float32,
    target_pose (6,), applied_action (clipped, 6), sim_unstable (bool).

    State: get_state() -> EnvState, set_state(EnvState) continues bit-exactly (rail pose and latch included).

    Version history: v0 (initial; the dense reward option added later, the sparse reward unchanged).
    """

    task = task_description = "mount the socket on the DIN rail"

    def _build_spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec.from_file(str(SCENE_XML))
        robot = build_panda_spec(SOCKET_TOOL)
        robot.nuser_actuator = -1  # the kitchen defaults declare actuator user data we do not use
        scene.attach(robot, frame=scene.worldbody.add_frame(), prefix=ROBOT_PREFIX)
        return scene

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        m, p = self.model, ROBOT_PREFIX
        self._rail_mocap = m.body("rail").mocapid[0]
        self._latch_q = m.joint(p + "latch").qposadr[0]
        self._catches = (m.site(p + "hook_catch").id, m.site(p + "latch_catch").id)
        self._latch_rest = self._latch_equilibrium()

    def _dynamics_changed(self) -> None:
        self._latch_rest = self._latch_equilibrium()  # a randomized latch spring rests elsewhere

    def _latch_equilibrium(self) -> float:
        """The latch's rest position against its (soft) stop under its preload, so that a reset starts at
        rest (from q = 0 it would spring into the stop and shake the wrist sensor): the q where its
        acceleration vanishes with the arm held still at home (bisection on a scratch MjData)."""
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[self.controller.qsl] = self.data.qpos[self.controller.qsl]
        dof = m.joint(ROBOT_PREFIX + "latch").dofadr[0]
        lo, hi = -LATCH_TRAVEL / 10, 0.0  # the stop's penetration lies between
        for _ in range(60):
            q = 0.5 * (lo + hi)
            d.qpos[self._latch_q] = q
            mujoco.mj_forward(m, d)
            d.qfrc_applied[:] = d.qfrc_bias  # hold everything still against gravity
            mujoco.mj_forward(m, d)
            if d.qacc[dof] > 0:  # pushed back out of the stop: the rest position is above q
                lo = q
            else:
                hi = q
        return 0.5 * (lo + hi)

    def _sample_hidden_state(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(HIDDEN_LOW, HIDDEN_HIGH).astype(np.float32)

    def _apply_hidden_state(self, hidden: np.ndarray) -> None:
        x, y, yaw = (float(v) for v in hidden)
        self.data.mocap_pos[self._rail_mocap] = (x, y, TABLE_Z)
        self.data.mocap_quat[self._rail_mocap] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        self.data.qpos[self._latch_q] = self._latch_rest

    @property
    def latch_deflection(self) -> float:
        return float(self.data.qpos[self._latch_q])

    def socket_pose_in_rail(self) -> tuple[np.ndarray, float, float]:
        """Socket centre (3,) in the rail frame (m), its yaw relative to the rail (rad, wrapped) and its tilt
        (rad, angle between the socket's base normal and the rail's z). Plain floats: it runs every step."""
        d, (x, y, yaw_rail) = self.data, (float(v) for v in self._hidden)
        R = d.site_xmat[self._tcp]  # (9,) row-major; columns: tool x, y, z; socket axes = (x, -y, -z)
        px, py, pz = (float(v) for v in d.site_xpos[self._tcp])
        c, s = math.cos(yaw_rail), math.sin(yaw_rail)
        dx, dy = px - x, py - y
        centre = np.array([c * dx + s * dy, -s * dx + c * dy, pz - TABLE_Z])
        yaw = wrap_angle(math.atan2(float(R[3]), float(R[0])) - yaw_rail)
        tilt = math.acos(min(1.0, max(-1.0, -float(R[8]))))
        return centre, yaw, tilt

    def teeth_clearance(self) -> tuple[float, float]:
        """m: how far the hook's and the latch's catch points are below their lips' underside (> 0: the
        tooth is under its lip)."""
        xpos = self.data.site_xpos
        hook, latch = self._catches
        return LIP_BOTTOM - (float(xpos[hook, 2]) - TABLE_Z), LIP_BOTTOM - (float(xpos[latch, 2]) - TABLE_Z)

    def _task_info(self) -> dict[str, Any]:
        centre, yaw, _ = self.socket_pose_in_rail()
        deflection = self.latch_deflection
        latched = (
            deflection < LATCH_CLOSED
            and min(self.teeth_clearance()) > -CATCH_TOLERANCE
            and abs(float(centre[0])) < MAX_SEATED_X
        )
        pos_error = math.hypot(float(centre[0]), float(centre[1]))
        ok = latched and pos_error < MAX_POS_ERROR and abs(yaw) < MAX_YAW_ERROR
        return {
            "is_success": bool(ok),
            "latched": bool(latched),
            "pos_error": pos_error,
            "yaw_error": yaw,
            "latch_deflection": deflection,
            "seat_height": float(centre[2] - RAIL_TOP),
        }

    def _dense_reward(self, info: dict[str, Any]) -> float:
        """Shaping term of the dense reward (the table of the class docstring)."""
        distance = math.hypot(float(info["pos_error"]), float(info["seat_height"]))
        position = min(distance / DENSE_POS_SCALE, 1.0)
        yaw = min(abs(float(info["yaw_error"])) / DENSE_YAW_SCALE, 1.0)
        return -0.5 * position - 0.25 * yaw - 0.25 * (0.0 if info["latched"] else 1.0)


TASK: Final = TaskSpec(
    name="snap_on",
    env_entry_point="sim_envs.tasks.snap_on:SnapOnEnv",
    gym_id="Seq2Seq/SnapOn-v0",
    lerobot_gym_id="sim_envs/SnapOnLeRobot-v0",
    task=SnapOnEnv.task,
    hidden_names=("rail_x", "rail_y", "rail_yaw"),
    hidden_units=("m", "m", "rad"),
    hidden_low=tuple(float(v) for v in HIDDEN_LOW),
    hidden_high=tuple(float(v) for v in HIDDEN_HIGH),
    exploration="sim_envs.experts.snap_on:SnapOnExplorationExpert",
    skill="sim_envs.experts.snap_on:SnapOnSkillExpert",
    blind_skill="sim_envs.experts.snap_on:blind_skill",
    metrics=(
        Metric("latched", "latched", "", "final"),
        Metric("pos_error", "position error", "m", "final"),
        Metric("yaw_error", "yaw error", "rad", "final"),
        Metric("latch_deflection", "peak latch deflection", "m", "max"),
    ),
    scene_bodies=("rail",),
    description="mount a socket on a DIN rail at a hidden pose (simulated; the paper's real snap-on task)",
)

__all__ = ["HIDDEN_HIGH", "HIDDEN_LOW", "SOCKET_TOOL", "TASK", "SnapOnEnv", "rail_to_world", "world_to_rail"]

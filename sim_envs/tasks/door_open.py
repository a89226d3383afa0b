"""Door-open task: geometry constants, reset distribution, success. The physics lives in base_env/robot."""

from __future__ import annotations

from typing import Any, Final

import mujoco
import numpy as np

from sim_envs.base_env import CONTROL_DT, MAX_DPOS, MAX_DROT, PHYSICS_DT, ImpedanceEnv
from sim_envs.robot import ASSETS_DIR, ROBOT_PREFIX, build_panda_spec
from sim_envs.tasks.registry import Metric, TaskSpec

SCENE_XML: Final = ASSETS_DIR / "door_scene.xml"

# Hidden state e = (x, y, yaw) of the cabin frame in the world (m, m, rad), drawn uniformly per episode.
NOMINAL_CABIN: Final = np.array([0.53, 0.0, 0.0])
HIDDEN_HALF_RANGE: Final = np.array([0.05, 0.05, np.deg2rad(15.0)])
HIDDEN_LOW: Final = (NOMINAL_CABIN - HIDDEN_HALF_RANGE).astype(np.float32)
HIDDEN_HIGH: Final = (NOMINAL_CABIN + HIDDEN_HALF_RANGE).astype(np.float32)

# Geometry in the cabin frame (m), mirrors assets/door_scene.xml (a test checks it against the model).
HINGE_XY: Final = np.array([0.01, 0.16])  # vertical hinge line
DOOR_FRONT_X: Final = 0.0  # front face of the closed door (the cabin frame's origin is at its centre)
GAP_XY: Final = np.array([-0.015, -0.11])  # centre of the gap behind the handle plate (closed door)
HANDLE_TOP_Z: Final = 0.27
HANDLE_POST_HINGE_Y: Final = -0.085  # hinge-side face of the hinge-side post (y of its +y face)
SUCCESS_ANGLE: Final = 0.58  # rad, as MiniTouch "Opening"
# Dense reward (reward_type="dense", the RL baselines): where the probe tip should go, see the docstring.
DENSE_GAP_Z: Final = 0.20  # m, tip height in the gap (the handle spans z 0.17-0.27)
DENSE_ABOVE_Z: Final = 0.33  # m, tip height above the gap, clear of the handle top (0.27)
DENSE_COLUMN_R: Final = 0.015  # m, horizontal radius around the gap within which the tip may descend
DENSE_HANDLE_BOTTOM_Z: Final = 0.17  # m, below it the tip is under the handle, not in the gap
DENSE_XY_SCALE: Final = 0.05  # m, horizontal distance scale of the reach term (tanh)
DENSE_Z_SCALE: Final = 0.40  # m, vertical distance at which the reach term's height part saturates (linear)
DENSE_TILT_SCALE: Final = 0.10  # rad, tilt scale of the reach term (tanh): the probe stays upright
VERSION: Final = "v0"


def cabin_to_world(hidden: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Points in the cabin frame (..., 2 or 3) -> world, for cabin pose hidden = (x, y, yaw)."""
    x, y, yaw = (float(v) for v in hidden)
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.asarray(local, dtype=np.float64)
    out = local.copy()
    out[..., 0] = x + c * local[..., 0] - s * local[..., 1]
    out[..., 1] = y + s * local[..., 0] + c * local[..., 1]
    return out


class DoorOpenEnv(ImpedanceEnv):
    """Seq2Seq/DoorOpen-v0: a Panda feels its way to open the door of a randomly placed cabin.

    A 7-DoF Franka Panda (gymnasium-robotics' packaged model, torque motors) holds a rigid probe (rod, radius
    8 mm, pointing down) through a wrist force/torque sensor and is driven by a Cartesian impedance controller
    (600 N/m, 40 N m/rad, damping ratio ~0.7/1; spring saturated per axis at 2.5 cm = 15 N and at 0.3 rad)
    computed at every physics step.
    A cabin with a door hinged on a vertical axis and a D handle at the top of the free edge stands in front
    of the robot at an unknown pose. Only touch reveals it: the robot must find the door face and the handle,
    slip the probe into the 3 cm gap behind the handle plate (about +-7 mm across the door) and pull.

    Rates: physics 500 Hz (dt 0.002 s, implicitfast); control/policy 10 Hz (50 substeps). Episode: at most
    `max_episode_steps` = 100 control steps (10 s); terminated on success or simulation blow-up.

    Observation (obs_type="state": Box(18,) float32; obs_type="lerobot": Dict(agent_pos=Box(18,));
    obs_type="pixels_agent_pos": also pixels=Box(render_height, render_width, 3) uint8, the rendered frame),
    layout of dataset_tools/schema.py:

    | idx   | meaning                                                        | bounds  | unit  |
    |-------|----------------------------------------------------------------|---------|-------|
    | 0-2   | external force on the tool fx fy fz, world frame               | +-1000  | N     |
    | 3-5   | external torque on the tool about the wrist F/T site, world    | +-1000  | N m   |
    | 6-8   | tcp (probe tip) position x y z, world frame                    | +-3     | m     |
    | 9-11  | rotation vector of R_ref^T R_ee (R_ref = home tool orientation)| +-pi    | rad   |
    | 12-14 | tcp linear velocity, world frame                               | +-20    | m/s   |
    | 15-17 | tool angular velocity, world frame                             | +-50    | rad/s |

    The wrench is the wrist sensor reading minus the tool's weight and linear inertia (accelerometer at the
    tool's centre of mass), so it is ~0 in free motion.

    Action (Box(6,) float32), a displacement of the impedance target pose, clipped to the bounds:

    | idx | meaning                                       | bounds          | unit |
    |-----|-----------------------------------------------|-----------------|------|
    | 0-2 | dx dy dz, target position, world frame        | +-MAX_DPOS=0.02 | m    |
    | 3-5 | drx dry drz, target rotation-vector coordinates| +-MAX_DROT=0.05 | rad  |

    target_{t+1} = target_t + clip(a_t) exactly, with R_target = R_ref exp(target[3:]). On reset the target is
    the current EE pose (robot at rest at the fixed home pose: tcp at (0.40, 0.00, 0.33) m, probe down).

    Reset distribution: hidden state e = (x, y, yaw) of the cabin frame (origin on the floor below the centre
    of the closed door's front face, x pointing into the cabin), uniform in
    x in [0.48, 0.58] m, y in [-0.05, 0.05] m, yaw in [-15, 15] deg (`HIDDEN_LOW`, `HIDDEN_HIGH`); the robot
    always starts at the same pose. e is in info["hidden_state"], never in the observation.

    Success: door hinge angle > 0.58 rad (MiniTouch "Opening").

    Reward: `reward_type="sparse"` (default): 1.0 on the success step, else 0. `reward_type="dense"` (for
    the RL baselines, lerobot_seq2seq/baselines): r = sparse + shaping, shaping in [-1, 0] (`_dense_reward`),
    and -(1 + steps left) more on a simulation blow-up (base_env):

    | term  | definition                                                                        | weight |
    |-------|-----------------------------------------------------------------------------------|--------|
    | reach | (tanh(d_xy / 5 cm) + min(d_z / 40 cm, 1) + tanh(tilt / 0.1 rad)) / 3. g: centre  | -0.5   |
    |       | of the gap behind the handle plate (x, y), turning with the door (hinge angle);   |        |
    |       | d_xy: horizontal distance of the tip to g; d_z = |z_tip - 0.20 m| when the tip is |        |
    |       | in the gap (within 1.5 cm of g horizontally and above the handle's bottom, z 0.17 |        |
    |       | m), else |z_tip - 0.33 m| + 0.13 m (over the handle top first: the gap is entered |        |
    |       | from above); tilt: angle of the tool from its upright home orientation            |        |
    | open  | 1 - clip(hinge angle / 0.58 rad, 0, 1)                                            | -0.5   |

    info: is_success, hinge_angle (rad), contact_force (|f_ext|, N), hidden_state (3,) float32,
    target_pose (6,), applied_action (clipped, 6), sim_unstable (bool).

    State: get_state() -> EnvState, set_state(EnvState) continues bit-exactly (cabin pose included).

    Version history: v0 (initial; the dense reward option added later, the sparse reward unchanged).
    """

    # The language task, read by lerobot-eval from every (async) sub-env; the recorder writes the same string.
    task = task_description = "open the door"

    def _build_spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec.from_file(str(SCENE_XML))
        robot = build_panda_spec()
        robot.nuser_actuator = -1  # the kitchen defaults declare actuator user data we do not use
        scene.attach(robot, frame=scene.worldbody.add_frame(), prefix=ROBOT_PREFIX)
        return scene

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        m = self.model
        self._hinge_q = m.joint("door_hinge").qposadr[0]
        self._cabin_mocap = m.body("cabin").mocapid[0]

    def _sample_hidden_state(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(HIDDEN_LOW, HIDDEN_HIGH).astype(np.float32)

    def _apply_hidden_state(self, hidden: np.ndarray) -> None:
        x, y, yaw = (float(v) for v in hidden)
        self.data.mocap_pos[self._cabin_mocap] = (x, y, 0.0)
        self.data.mocap_quat[self._cabin_mocap] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))

    @property
    def hinge_angle(self) -> float:
        return float(self.data.qpos[self._hinge_q])

    def _task_info(self) -> dict[str, Any]:
        angle = self.hinge_angle
        return {"is_success": bool(angle > SUCCESS_ANGLE), "hinge_angle": angle}

    def gap_point(self, angle: float) -> np.ndarray:
        """World (x, y) (2,) of the centre of the gap behind the handle plate with the door open by `angle`
        (rad): the door turns by -angle about the hinge line, in the cabin frame."""
        c, s = np.cos(angle), np.sin(angle)
        rel = GAP_XY - HINGE_XY
        local = HINGE_XY + np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
        return cabin_to_world(self._hidden, local)

    def _dense_reward(self, info: dict[str, Any]) -> float:
        """Shaping term of the dense reward (the table of the class docstring)."""
        angle = float(info["hinge_angle"])
        tip = self.data.site_xpos[self._tcp]
        gap = self.gap_point(angle)
        horizontal = float(np.hypot(tip[0] - gap[0], tip[1] - gap[1]))
        if horizontal < DENSE_COLUMN_R and tip[2] > DENSE_HANDLE_BOTTOM_Z:
            d_z = abs(float(tip[2]) - DENSE_GAP_Z)
        else:
            d_z = abs(float(tip[2]) - DENSE_ABOVE_Z) + (DENSE_ABOVE_Z - DENSE_GAP_Z)
        tilt = float(np.linalg.norm(self.ee_pose()[3:]))  # rad, from the home (upright) orientation
        reach = (
            np.tanh(horizontal / DENSE_XY_SCALE)
            + min(d_z / DENSE_Z_SCALE, 1.0)
            + np.tanh(tilt / DENSE_TILT_SCALE)
        ) / 3.0
        opened = min(max(angle / SUCCESS_ANGLE, 0.0), 1.0)
        return float(-0.5 * reach - 0.5 * (1.0 - opened))


TASK: Final = TaskSpec(
    name="door_open",
    env_entry_point="sim_envs.tasks.door_open:DoorOpenEnv",
    gym_id="Seq2Seq/DoorOpen-v0",
    lerobot_gym_id="sim_envs/DoorOpenLeRobot-v0",
    task=DoorOpenEnv.task,
    hidden_names=("cabin_x", "cabin_y", "cabin_yaw"),
    hidden_units=("m", "m", "rad"),
    hidden_low=tuple(float(v) for v in HIDDEN_LOW),
    hidden_high=tuple(float(v) for v in HIDDEN_HIGH),
    exploration="sim_envs.experts.exploration:ExplorationExpert",
    skill="sim_envs.experts.door_skill:DoorSkillExpert",
    blind_skill="sim_envs.experts.door_skill:blind_skill",
    metrics=(Metric("hinge_angle", "hinge angle", "rad", "final"),),
    scene_bodies=("cabin", "door"),
    description="open the door of a randomly placed cabin (simulated; the paper's door-open task)",
)

__all__ = [
    "CONTROL_DT",
    "HIDDEN_HIGH",
    "HIDDEN_LOW",
    "MAX_DPOS",
    "MAX_DROT",
    "PHYSICS_DT",
    "TASK",
    "DoorOpenEnv",
    "cabin_to_world",
]

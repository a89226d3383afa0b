"""Template gym env for a Panda under Cartesian impedance control (Gymnasium-Robotics' template method).

step(a): validate -> clip to the action bounds -> move the impedance target -> N_SUBSTEPS physics steps, each
with the impedance torque computed from the live kinematics -> 18-D observation. Task files subclass
`ImpedanceEnv` and only add geometry, the reset distribution and success.

The physics steps run in `ImpedanceController.substeps`: in compiled C (sim_envs/_impedance.c, built by
`pip install -e .`) by default, one call per control step; in Python when `native_controller=False`,
SEQ2SEQ_NATIVE_CONTROLLER=0 or the extension is not built (then with one warning). Same law, same results
to rounding (sim_envs/native_controller.py says which path runs and why).

Rates: physics_dt = 0.002 s (500 Hz), control_dt = 0.1 s (10 Hz), N_SUBSTEPS = 50.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Final

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from sim_envs.randomization import Draw, Perturber, Randomization, parse
from sim_envs.robot import (
    HOME_QPOS,
    ROBOT_PREFIX,
    ImpedanceController,
    ImpedanceGains,
    mat_to_rotvec,
    rotvec_to_mat,
)
from sim_envs.tasks.registry import OBS_TYPES  # the one list, with the registry's gym ids

PHYSICS_DT: Final = 0.002  # s, 500 Hz
N_SUBSTEPS: Final = 50
CONTROL_DT: Final = PHYSICS_DT * N_SUBSTEPS  # s, 10 Hz policy rate

MAX_DPOS: Final = 0.02  # m per control step, translation bound (each of dx, dy, dz)
MAX_DROT: Final = 0.05  # rad per control step, rotation-vector bound (each of drx, dry, drz)
ACTION_HIGH: Final = np.array([MAX_DPOS] * 3 + [MAX_DROT] * 3, dtype=np.float32)
ACTION_LOW: Final = -ACTION_HIGH

OBS_DIM: Final = 18
ACTION_DIM: Final = 6
REWARD_TYPES: Final = ("sparse", "dense")
# Observation bounds (generous physical limits; the wrench saturates far below them in normal use).
OBS_HIGH: Final = np.array([1000.0] * 6 + [3.0] * 3 + [np.pi] * 3 + [20.0] * 3 + [50.0] * 3, dtype=np.float32)
MAX_JOINT_SPEED: Final = 20.0  # rad/s; beyond this the simulation is declared unstable


@dataclass(frozen=True)
class EnvState:
    """Everything needed to continue an episode exactly: MuJoCo's integration state (qpos, qvel, act,
    warm start, ctrl, mocap poses = the cabin pose, ...) plus the env's own variables."""

    physics: np.ndarray
    target: np.ndarray
    elapsed_steps: int
    hidden_state: np.ndarray
    last_action: np.ndarray
    last_obs: np.ndarray
    rng_state: dict[str, Any] = field(default_factory=dict)
    perturbation: Draw | None = None  # the episode's randomization draw and sensor state (None: off)


class ImpedanceEnv(gym.Env[Any, np.ndarray], abc.ABC):
    """Base env; see the task subclasses for the spec (observation/action tables)."""

    metadata = {  # noqa: RUF012
        "render_modes": ["rgb_array"],
        "render_fps": round(1 / CONTROL_DT),
    }

    def __init__(
        self,
        obs_type: str = "state",
        render_mode: str | None = None,
        gains: ImpedanceGains | None = None,
        max_episode_steps: int = 100,
        render_width: int = 320,
        render_height: int = 240,
        camera: str = "overview",
        native_controller: bool | None = None,
        randomization: Randomization | str | None = None,
        reward_type: str = "sparse",
    ) -> None:
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type={obs_type!r}, expected one of {OBS_TYPES}")
        if reward_type not in REWARD_TYPES:
            raise ValueError(
                f"reward_type={reward_type!r}, expected one of {REWARD_TYPES} (dense: the RL baselines' "
                "shaped reward, see the task's docstring)"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r}, expected None or one of {self.metadata['render_modes']}"
            )
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps={max_episode_steps}, expected >= 1")
        if obs_type == "pixels_agent_pos" and render_mode != "rgb_array":
            raise ValueError(
                f"obs_type='pixels_agent_pos' renders a frame into every observation: it needs "
                f"render_mode='rgb_array', got render_mode={render_mode!r}"
            )
        self.obs_type = obs_type
        self.reward_type = reward_type
        self.render_mode = render_mode
        self.max_episode_steps = max_episode_steps
        self.render_width, self.render_height, self.camera = render_width, render_height, camera
        self.control_dt, self.physics_dt, self.n_substeps = CONTROL_DT, PHYSICS_DT, N_SUBSTEPS

        spec = self._build_spec()
        spec.option.timestep = PHYSICS_DT
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.gains = gains or ImpedanceGains()
        self.controller = ImpedanceController(self.model, self.data, self.gains, native=native_controller)
        m = self.model
        p = ROBOT_PREFIX
        self._tcp = m.site(p + "tcp").id
        self._ft = m.site(p + "ft_sensor").id
        self._com = m.site(p + "tool_com").id
        # The mass below the F/T sensor (the tool and any child bodies, e.g. a latch): its weight and
        # inertia are removed from the reading (`external_wrench`).
        self._tool_mass = float(m.body_subtreemass[m.site_bodyid[self._ft]])
        self._sens = {
            n: slice(m.sensor(p + n).adr[0], m.sensor(p + n).adr[0] + 3)
            for n in ("wrist_force", "wrist_torque", "tool_acc")
        }
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state_size = mujoco.mj_stateSize(m, self._state_spec)

        # Reference tool orientation R_ref: the home orientation (probe pointing down).
        self._set_home()
        mujoco.mj_forward(m, self.data)
        self.R_ref = self.data.site_xmat[self._tcp].reshape(3, 3).copy()

        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, shape=(ACTION_DIM,), dtype=np.float32)
        state_box = spaces.Box(-OBS_HIGH, OBS_HIGH, shape=(OBS_DIM,), dtype=np.float32)
        self.observation_space: spaces.Space[Any] = state_box
        if obs_type == "lerobot":
            self.observation_space = spaces.Dict({"agent_pos": state_box})
        elif obs_type == "pixels_agent_pos":
            pixels = spaces.Box(0, 255, shape=(render_height, render_width, 3), dtype=np.uint8)
            self.observation_space = spaces.Dict({"agent_pos": state_box, "pixels": pixels})
        self._target = np.zeros(6)  # (6,) target pose: position (m) + rotation vector wrt R_ref (rad)
        self._hidden: np.ndarray = np.zeros(3, dtype=np.float32)
        self._last_action: np.ndarray = np.zeros(ACTION_DIM, dtype=np.float32)
        self._last_obs: np.ndarray = np.zeros(OBS_DIM, dtype=np.float32)
        self._elapsed = 0
        self._unstable = False
        self._renderer: mujoco.Renderer | None = None
        self._vel = np.zeros(6)
        self.randomization = parse(randomization)  # off by default: nothing is drawn or changed
        self._perturber: Perturber | None = None
        if not self.randomization.off:
            self._perturber = self._make_perturber(self.randomization)

    # ---- task hooks ------------------------------------------------------------------------------------
    @abc.abstractmethod
    def _build_spec(self) -> mujoco.MjSpec:
        """Scene + robot spec (robot sites `tcp`, `ft_sensor`, `tool_com`, sensors must exist)."""

    @abc.abstractmethod
    def _sample_hidden_state(self, rng: np.random.Generator) -> np.ndarray:
        """Draw the hidden task state e (3,) for a new episode."""

    @abc.abstractmethod
    def _apply_hidden_state(self, hidden: np.ndarray) -> None:
        """Place the task objects in `self.data` according to e (before mj_forward)."""

    @abc.abstractmethod
    def _task_info(self) -> dict[str, Any]:
        """Task entries of `info` (must include `is_success`)."""

    def _reward(self, info: dict[str, Any]) -> float:
        """Sparse (default): 1.0 on the success step, else 0. Dense (`reward_type="dense"`, for the RL
        baselines): the sparse reward + the task's shaping term `_dense_reward(info)` (in [-1, 0]), and on a
        simulation blow-up -(1 + steps left), so that ending an episode that way never pays."""
        sparse = float(info["is_success"])
        if self.reward_type == "sparse":
            return sparse
        reward = sparse + self._dense_reward(info)
        if info["sim_unstable"]:
            reward -= 1.0 + float(self.max_episode_steps - self._elapsed)
        return reward

    def _dense_reward(self, info: dict[str, Any]) -> float:
        """The task's shaping term of the dense reward, in [-1, 0] (0: nothing left to improve)."""
        raise NotImplementedError(
            f"{type(self).__name__} has no dense reward: implement _dense_reward, or use reward_type='sparse'"
        )

    def _dynamics_changed(self) -> None:
        """Called when the randomization changed the model's parameters, before the objects are placed
        (e.g. the snap-on latch's rest position depends on its spring)."""

    def _make_perturber(self, config: Randomization) -> Perturber:
        """The perturber of this env: every colliding geom's friction (scene and tool), the task objects'
        joints (every hinge / slide that is not the arm's), the preloaded springs among them."""
        m = self.model
        geoms = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
        arm = range(self.controller.dsl.start, self.controller.dsl.stop)
        movable = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))
        joints = [j for j in range(m.njnt) if m.jnt_dofadr[j] not in arm and int(m.jnt_type[j]) in movable]
        springs = [
            j for j in joints
            if m.jnt_stiffness[j] > 0 and m.qpos_spring[m.jnt_qposadr[j]] != m.qpos0[m.jnt_qposadr[j]]
        ]  # fmt: skip
        return Perturber(config, m, self.control_dt, geoms, joints, springs)

    # ---- gym API ---------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._set_home()
        fixed = (options or {}).get("hidden_state")
        if fixed is not None:  # a chosen pose (repeatability tests), instead of a draw
            self._hidden = self._check_hidden_state(fixed)
        else:
            self._hidden = np.asarray(self._sample_hidden_state(self.np_random), dtype=np.float32)
        if self._perturber is not None:  # drawn after e, from its own generator: same e with or without
            draw = self._perturber.start(int(self.np_random.integers(2**63)), 7)
            self._perturber.apply_dynamics(self.controller)
            self._dynamics_changed()
            self.data.qpos[self.controller.qsl] = HOME_QPOS + draw.jitter
        self._apply_hidden_state(self._hidden)
        mujoco.mj_forward(m, d)
        self._target = self.ee_pose()  # robot at rest at home: target = current EE pose
        self._sync_controller_target()
        d.ctrl[:] = self.controller.compute()  # holding torque, so the first sensor reading is at rest
        mujoco.mj_forward(m, d)
        self._elapsed = 0
        self._unstable = False
        self._last_action = np.zeros(ACTION_DIM, dtype=np.float32)
        self._last_obs = self._compute_obs()
        return self._format_obs(self._observe(self._last_obs)), self._info()

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = self._validate_action(action)
        clipped = np.clip(a, ACTION_LOW, ACTION_HIGH).astype(np.float32)
        self._target += clipped.astype(np.float64)  # target_{t+1} = target_t + clip(a_t), exactly
        self._sync_controller_target()
        self._last_action = clipped
        self._substeps(N_SUBSTEPS)
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)  # fresh kinematics and sensors for the observation
        self._elapsed += 1
        self._unstable = self._check_unstable()
        if self._unstable:
            obs = self._last_obs  # keep the last finite observation; the episode ends here
        else:
            obs = self._compute_obs()
            self._last_obs = obs
        info = self._info()
        terminated = bool(info["is_success"]) or self._unstable
        truncated = self._elapsed >= self.max_episode_steps and not terminated
        return self._format_obs(self._observe(obs)), self._reward(info), terminated, truncated, info

    def _substeps(self, n: int) -> None:
        """n physics steps, the impedance torque recomputed from the live kinematics before each (compiled
        loop or Python loop, see the module docstring)."""
        self.controller.substeps(n)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.render_height, self.render_width)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ---- state save / restore --------------------------------------------------------------------------
    def get_state(self) -> EnvState:
        physics = np.empty(self._state_size)
        mujoco.mj_getState(self.model, self.data, physics, self._state_spec)
        return EnvState(
            physics=physics,
            target=self._target.copy(),
            elapsed_steps=self._elapsed,
            hidden_state=self._hidden.copy(),
            last_action=self._last_action.copy(),
            last_obs=self._last_obs.copy(),
            rng_state=dict(self.np_random.bit_generator.state),
            perturbation=None
            if self._perturber is None or self._perturber.draw is None
            else self._perturber.draw.copy(),
        )

    def set_state(self, state: EnvState) -> None:
        if state.physics.shape != (self._state_size,):
            raise ValueError(
                f"state.physics has shape {state.physics.shape}, expected ({self._state_size},): "
                "was the state saved from a different model?"
            )
        if (state.perturbation is None) != (self._perturber is None):
            raise ValueError(
                f"state saved {'with' if state.perturbation is not None else 'without'} randomization, but "
                f"this env's randomization is {self.randomization.name!r}: restore it into an env made the "
                "same way"
            )
        if self._perturber is not None and state.perturbation is not None:
            self._perturber.restore(state.perturbation, self.controller)
        mujoco.mj_setState(self.model, self.data, state.physics, self._state_spec)
        mujoco.mj_forward(self.model, self.data)
        self._target = state.target.copy()
        self._sync_controller_target()
        self._elapsed = state.elapsed_steps
        self._hidden = state.hidden_state.copy()
        self._last_action = state.last_action.copy()
        self._last_obs = state.last_obs.copy()
        self._unstable = False
        if state.rng_state:
            self.np_random.bit_generator.state = state.rng_state

    # ---- helpers ---------------------------------------------------------------------------------------
    @property
    def target_pose(self) -> np.ndarray:
        """Impedance target (6,): position (m, world) + rotation vector of R_ref^T R_target (rad)."""
        return self._target.copy()

    @property
    def hidden_state(self) -> np.ndarray:
        return self._hidden.copy()

    def place_objects(self, hidden: np.ndarray) -> None:
        """Put the task objects at hidden state `hidden` (3,) and update the kinematics, nothing else: for
        tools that draw the scene at a hypothetical pose (seq2seq-replay's estimate) on an env of their own,
        never during an episode (the physics state is not made consistent with it)."""
        self._apply_hidden_state(np.asarray(hidden, dtype=np.float64))
        mujoco.mj_kinematics(self.model, self.data)

    @property
    def task_name(self) -> str:
        """This env's task in the registry (sim_envs.tasks), e.g. "door_open"."""
        from sim_envs.tasks.registry import task_of_env

        return task_of_env(self).name

    def ee_pose(self) -> np.ndarray:
        """EE (tcp) pose (6,): position (m, world) + rotation vector of R_ref^T R_ee (rad)."""
        d = self.data
        R = d.site_xmat[self._tcp].reshape(3, 3)
        return np.concatenate([d.site_xpos[self._tcp], mat_to_rotvec(self.R_ref.T @ R)])

    def external_wrench(self) -> np.ndarray:
        """External wrench on the tool (6,), world frame: force (N), torque about the F/T site (N m).

        The sensors measure what the hand exerts on the tool; the tool's weight and linear inertia are removed
        with the accelerometer at its centre of mass (a - g): F_ext = m (a - g) - F_hand,
        tau_ext = r_com x m (a - g) - tau_hand, m the mass below the sensor (the tool's small rotational
        inertia, and the offset of child bodies such as the snap-on latch from the tool's centre of mass,
        are neglected)."""
        d, s = self.data, self.sensor_slices
        R = d.site_xmat[self._ft].reshape(3, 3)
        inertial = self._tool_mass * (d.site_xmat[self._com].reshape(3, 3) @ d.sensordata[s["tool_acc"]])
        force = inertial - R @ d.sensordata[s["wrist_force"]]
        r = d.site_xpos[self._com] - d.site_xpos[self._ft]
        # r x inertial, written out: np.cross costs ~30 us per call in axis bookkeeping (same arithmetic)
        cross = np.array(
            [
                r[1] * inertial[2] - r[2] * inertial[1],
                r[2] * inertial[0] - r[0] * inertial[2],
                r[0] * inertial[1] - r[1] * inertial[0],
            ]
        )
        torque = cross - R @ d.sensordata[s["wrist_torque"]]
        return np.concatenate([force, torque])

    @property
    def sensor_slices(self) -> dict[str, slice]:
        return self._sens

    def _compute_obs(self) -> np.ndarray:
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._tcp, self._vel, 0)
        obs = np.concatenate([self.external_wrench(), self.ee_pose(), self._vel[3:], self._vel[:3]])
        return obs.astype(np.float32)

    def _observe(self, clean: np.ndarray) -> np.ndarray:
        """What the policy gets: the clean observation through the randomization's sensor pipeline (bias,
        drift, noise, filter, latency); the clean one when that is off. `info` always reports the clean
        contact force."""
        p = self._perturber
        if p is None or not self.randomization.sensor:
            return clean
        return p.observe(clean, self._elapsed * self.control_dt)

    def _format_obs(self, obs: np.ndarray) -> Any:
        if self.obs_type == "state":
            return obs.copy()
        if self.obs_type == "lerobot":
            return {"agent_pos": obs.copy()}
        return {"agent_pos": obs.copy(), "pixels": self.render()}

    def _info(self) -> dict[str, Any]:
        info = self._task_info()
        info.update(
            contact_force=float(np.linalg.norm(self._last_obs[:3])),
            hidden_state=self._hidden.copy(),
            target_pose=self._target.astype(np.float32),
            applied_action=self._last_action.copy(),
            sim_unstable=self._unstable,
        )
        return info

    def _set_home(self) -> None:
        self.data.qpos[self.controller.qsl] = HOME_QPOS
        self.data.qvel[:] = 0.0

    def _sync_controller_target(self) -> None:
        self.controller.set_target(self._target[:3], self.R_ref @ rotvec_to_mat(self._target[3:]))

    def _check_unstable(self) -> bool:
        d = self.data
        if d.warning.number.any():
            return True
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return True
        return bool(np.abs(d.qvel[self.controller.dsl]).max() > MAX_JOINT_SPEED)

    @staticmethod
    def _check_hidden_state(value: Any) -> np.ndarray:
        h = np.asarray(value, dtype=np.float32)
        if h.shape != (3,) or not np.all(np.isfinite(h)):
            raise ValueError(
                f"options['hidden_state'] = {value!r}, expected 3 finite numbers (x m, y m, yaw rad)"
            )
        return h

    @staticmethod
    def _validate_action(action: Any) -> np.ndarray:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"action must be array-like of 6 floats (dx, dy, dz, drx, dry, drz), got {action!r}"
            ) from exc
        if a.shape != (ACTION_DIM,):
            raise ValueError(
                f"action has shape {a.shape}, expected ({ACTION_DIM},): "
                "(dx, dy, dz) m and (drx, dry, drz) rad"
            )
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(
                f"action has non-finite entries at indices {bad}, expected finite values; got {a.tolist()}"
            )
        return a

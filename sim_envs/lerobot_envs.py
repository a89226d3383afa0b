"""LeRobot EnvConfigs of the tasks (`--env.type=door_open`, `--env.type=snap_on`, ...), one per task.

Importing this module registers, for every task of `sim_envs.tasks` (and every task registered later, e.g.
by a test: it listens to the registry), an `EnvConfig` subclass under the task's name; the plugin module
`lerobot_policy_seq2seq` imports it. The classes are named after the task (`DoorOpenEnvConfig`,
`SnapOnEnvConfig`).

LeRobot 0.7 builds the envs itself from `sim_settings()` (`lerobot.envs.make_env`: its own vector env, no
autoreset, observations with LeRobot keys): the config describes the task as a Gymnasium env (LeRobot's
integration "gym"), its LeRobot twin id (e.g. `sim_envs/DoorOpenLeRobot-v0`, importable namespace: async
workers import it to register the id) with `gym_kwargs`, 6-D end-effector displacements (control mode
"delta"), the component names of observation.state and of the action (dataset_tools/schema.py's), and the
language task. The observation is `obs_type="pixels_agent_pos"`: `agent_pos` (LeRobot's
`observation.state`, 18-D) and the rendered frame `pixels` (`observation.image`), which lerobot-eval needs for
its videos (it takes them from the observation); policies read observation.state only.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, make_dataclass
from typing import Any

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

from dataset_tools.schema import ACTION_NAMES, ROBOT_TYPE, STATE_NAMES  # the one definition (numpy only)
from sim_envs.base_env import ACTION_DIM, CONTROL_DT, OBS_DIM
from sim_envs.tasks import TaskSpec, get_task, on_register


@dataclass
class Seq2SeqEnvConfig(EnvConfig):
    """A task of sim_envs: Panda, wrench + EE pose/velocity observation, 6-D EE displacement. Not registered
    itself: each task gets a subclass whose `task` is its LeRobot gym id's name (e.g. DoorOpenLeRobot-v0)."""

    task: str | None = None
    fps: int = round(1 / CONTROL_DT)
    episode_length: int = 100
    render_mode: str = "rgb_array"
    render_width: int = 320
    render_height: int = 240
    # Sensor and dynamics perturbations (sim_envs.randomization): "off", "realistic" or factors "bias,latency"
    randomize: str = "off"
    # The policy-side features, as lerobot-eval reads them from the env's descriptor (images channel last).
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(OBS_DIM,)),
            OBS_IMAGE: PolicyFeature(type=FeatureType.VISUAL, shape=(240, 320, 3)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, OBS_STATE: OBS_STATE, OBS_IMAGE: OBS_IMAGE}
    )

    def __post_init__(self) -> None:
        # The frame's shape follows the render size (--env.render_width / --env.render_height).
        if OBS_IMAGE in self.features:
            shape = (self.render_height, self.render_width, 3)
            self.features[OBS_IMAGE] = PolicyFeature(type=FeatureType.VISUAL, shape=shape)

    @property
    def package_name(self) -> str:
        """The package whose import registers the gym ids (LeRobot imports the id's namespace)."""
        return "sim_envs"

    @property
    def task_spec(self) -> TaskSpec:
        """The registry entry of this config's task."""
        return get_task(self.gym_id)

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_type": "pixels_agent_pos",
            "render_mode": self.render_mode,
            "render_width": self.render_width,
            "render_height": self.render_height,
            "max_episode_steps": self.episode_length,
            "randomization": self.randomize,
        }

    def sim_settings(self) -> dict[str, Any]:
        """LeRobot 0.7's description of the env (`lerobot.envs.make_env` builds it from this): the Gymnasium
        env `gym_id` with `gym_kwargs`, 6-D end-effector displacements, named components, the language
        task."""
        return {
            "type": "gym",
            "task": self.task,
            "fps": self.fps,
            "control_mode": "delta",
            "state_names": STATE_NAMES,
            "action_names": ACTION_NAMES,
            "robot_type": ROBOT_TYPE,
            "kwargs": {
                "gym_id": self.gym_id,
                "gym_kwargs": self.gym_kwargs,
                "disable_env_checker": self.disable_env_checker,
                # The env's task_description (what lerobot-eval hands a language-conditioned policy).
                "instruction": self.task_spec.task,
            },
        }


def config_class_name(spec: TaskSpec) -> str:
    return "".join(part.capitalize() for part in spec.name.split("_")) + "EnvConfig"


def _register(spec: TaskSpec) -> None:
    """An EnvConfig subclass for `spec`, registered under its name and importable from this module."""
    name = config_class_name(spec)
    module = sys.modules[__name__]
    if getattr(module, name, None) is not None:
        return
    namespace, task = spec.lerobot_gym_id.split("/", 1)
    cls = make_dataclass(
        name,
        [
            ("task", str | None, field(default=task)),
            ("episode_length", int, field(default=spec.max_episode_steps)),
        ],
        bases=(Seq2SeqEnvConfig,),
        namespace={
            "__doc__": f"{spec.lerobot_gym_id}: {spec.description or spec.task}.",
            "__module__": __name__,
            # the gym id is `<package_name>/<task>`: the spec's LeRobot twin
            "package_name": property(lambda self: namespace),
        },
    )
    EnvConfig.register_subclass(spec.name)(cls)
    setattr(module, name, cls)


on_register(_register)

DoorOpenEnvConfig: type[Seq2SeqEnvConfig] = getattr(sys.modules[__name__], "DoorOpenEnvConfig")  # noqa: B009
SnapOnEnvConfig: type[Seq2SeqEnvConfig] = getattr(sys.modules[__name__], "SnapOnEnvConfig")  # noqa: B009

__all__ = ["DoorOpenEnvConfig", "Seq2SeqEnvConfig", "SnapOnEnvConfig", "config_class_name"]

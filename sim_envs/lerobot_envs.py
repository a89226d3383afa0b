"""LeRobot EnvConfig for the door-open task (`--env.type=door_open`).

Importing this module registers both the gymnasium ids (via `sim_envs`) and the LeRobot env config; the
plugin module `lerobot_policy_seq2seq` imports it. lerobot-eval maps the env's observation key `agent_pos` to
`observation.state` (18-D, schema of dataset_tools/schema.py), so the env is made with obs_type="lerobot".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

import sim_envs
from sim_envs.base_env import ACTION_DIM, CONTROL_DT, OBS_DIM


@EnvConfig.register_subclass("door_open")
@dataclass
class DoorOpenEnvConfig(EnvConfig):
    """Seq2Seq/DoorOpenLeRobot-v0: Panda, wrench + EE pose/velocity observation, 6-D EE displacement."""

    task: str | None = "DoorOpenLeRobot-v0"
    fps: int = round(1 / CONTROL_DT)
    episode_length: int = sim_envs.MAX_EPISODE_STEPS
    render_mode: str = "rgb_array"
    render_width: int = 320
    render_height: int = 240
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(OBS_DIM,)),
        }
    )
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE})

    @property
    def package_name(self) -> str:
        return "sim_envs"

    @property
    def gym_id(self) -> str:
        return f"Seq2Seq/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_type": "lerobot",
            "render_mode": self.render_mode,
            "render_width": self.render_width,
            "render_height": self.render_height,
            "max_episode_steps": self.episode_length,
        }


__all__ = ["DoorOpenEnvConfig"]

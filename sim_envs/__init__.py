"""MuJoCo Franka Panda tasks for tactile (wrench-only) imitation learning.

Importing this package registers the gymnasium ids:
- `Seq2Seq/DoorOpen-v0`: `sim_envs.tasks.door_open.DoorOpenEnv`, Box(18,) observation (obs_type="state").
- `Seq2Seq/DoorOpenLeRobot-v0`: the same env with a Dict observation {"agent_pos": (18,)} for LeRobot.
"""

from __future__ import annotations

import gymnasium as gym

DOOR_OPEN_ID = "Seq2Seq/DoorOpen-v0"
DOOR_OPEN_LEROBOT_ID = "Seq2Seq/DoorOpenLeRobot-v0"
MAX_EPISODE_STEPS = 100


def _register() -> None:
    for env_id, obs_type in ((DOOR_OPEN_ID, "state"), (DOOR_OPEN_LEROBOT_ID, "lerobot")):
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="sim_envs.tasks.door_open:DoorOpenEnv",
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs={"obs_type": obs_type, "max_episode_steps": MAX_EPISODE_STEPS},
            )


_register()

__all__ = ["DOOR_OPEN_ID", "DOOR_OPEN_LEROBOT_ID", "MAX_EPISODE_STEPS"]

"""MuJoCo Franka Panda tasks for tactile (wrench-only) imitation learning.

Importing this package registers every task of the registry (`sim_envs.tasks`) with gymnasium, each with a
Box(18,) observation id and a LeRobot twin with a Dict observation {"agent_pos": (18,)} (with
obs_type="pixels_agent_pos" also {"pixels": (H, W, 3)}, as LeRobot makes it):
- `door_open`: `Seq2Seq/DoorOpen-v0`, `sim_envs/DoorOpenLeRobot-v0` (sim_envs.tasks.door_open.DoorOpenEnv);
- `snap_on`: `Seq2Seq/SnapOn-v0`, `sim_envs/SnapOnLeRobot-v0` (sim_envs.tasks.snap_on.SnapOnEnv).
"""

from __future__ import annotations

from sim_envs.tasks import door_open, get_task, task_names

DOOR_OPEN_ID = door_open.TASK.gym_id
DOOR_OPEN_LEROBOT_ID = door_open.TASK.lerobot_gym_id
MAX_EPISODE_STEPS = door_open.TASK.max_episode_steps

__all__ = ["DOOR_OPEN_ID", "DOOR_OPEN_LEROBOT_ID", "MAX_EPISODE_STEPS", "get_task", "task_names"]

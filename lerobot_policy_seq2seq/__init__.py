"""The module LeRobot discovers (distribution `lerobot_policy_seq2seq`).

lerobot-train / lerobot-eval import every installed distribution named `lerobot_policy_*`; importing
this one registers the policy types `seq2seq` and `bc_lstm`, the Table I baselines `act_state` and
`diffusion_state` (LeRobot's ACT and Diffusion on observation.state only), the simulated envs, and the
Franka robot `franka_seq2seq` (lerobot_robot_franka_seq2seq: one distribution, see docs/hardware.md).
"""

import lerobot_seq2seq  # noqa: F401  registers the policy configs
import sim_envs.lerobot_envs  # noqa: F401  registers the EnvConfigs and gymnasium ids
from lerobot_robot_franka_seq2seq import config_franka_seq2seq  # noqa: F401  --robot.type=franka_seq2seq
from lerobot_seq2seq import configuration_state_only  # noqa: F401  act_state, diffusion_state (imports ACT)

__all__: list[str] = []

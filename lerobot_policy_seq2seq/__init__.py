"""The module LeRobot discovers (distribution `lerobot_policy_seq2seq`).

lerobot-train / lerobot-eval import every installed distribution named `lerobot_policy_*`; importing
this one registers the policy types `seq2seq` and `bc_lstm` and the simulated envs (`door_open`).
"""

import lerobot_seq2seq  # noqa: F401  registers the policy configs
import sim_envs.lerobot_envs  # noqa: F401  registers the EnvConfigs and gymnasium ids

__all__: list[str] = []

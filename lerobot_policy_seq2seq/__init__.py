"""The module LeRobot discovers (distribution `lerobot_policy_seq2seq`).

lerobot-train / lerobot-eval import every installed distribution named `lerobot_policy_*`; importing
this one registers the policy types `seq2seq` and `bc_lstm`, the Table I baselines `act_state` and
`diffusion_state` (LeRobot's ACT and Diffusion on observation.state only), the simulated envs, and the
robot `seq2seq_sim` and teleoperator `seq2seq_expert` (lerobot_seq2seq/devices: lerobot-record with the
scripted expert), and the Franka robot `franka_seq2seq` (lerobot_robot_franka_seq2seq, shipped in this
distribution: docs/hardware.md).
"""

import lerobot_seq2seq.configuration_bc_lstm  # registers bc_lstm
import lerobot_seq2seq.configuration_seq2seq  # registers seq2seq
import lerobot_seq2seq.devices  # noqa: F401  registers the robot and teleoperator configs
import sim_envs.lerobot_envs  # noqa: F401  registers the EnvConfigs and gymnasium ids
from lerobot_robot_franka_seq2seq import config_franka_seq2seq  # noqa: F401  --robot.type=franka_seq2seq
from lerobot_seq2seq import configuration_state_only  # noqa: F401  act_state, diffusion_state (imports ACT)

__all__: list[str] = []

"""Our sim tasks as a LeRobot robot and their scripted expert as a LeRobot teleoperator (LeRobot 0.7.1).

`lerobot-record --robot.type=seq2seq_sim --robot.env.type=door_open --teleop.type=seq2seq_expert ...`
records the expert's demonstrations through LeRobot's own record loop. Importing this package registers the
two config types (`lerobot_policy_seq2seq` imports it); the devices themselves are found by LeRobot's naming
convention (`Seq2SeqSimConfig` -> `seq2seq_sim.Seq2SeqSim`, `Seq2SeqExpertConfig` ->
`seq2seq_expert.Seq2SeqExpert`) and imported only when built.

The coupling between the two, said plainly. lerobot-record builds the robot and the teleoperator from two
separate configs and hands neither to the other, and a teleoperator's `get_action()` gets no observation;
the scripted expert must see the env (its skill is planned from the hidden object pose in `info`). So the
teleoperator names its robot, `--teleop.robot_id` = `--robot.id` (both default `seq2seq_sim`), and finds it
at `connect()` among the `Seq2SeqSim` robots alive in this process (`seq2seq_sim.paired_robot`); it then
reads the env through `Seq2SeqSim.expert_view()` only, and tells the robot what it did through its action:
the 6-D displacement, `phase` (which expert made it) and `end_of_demonstration` (the skill's last action).

What lerobot-record 0.7.1 cannot write, and the route taken. Its dataset features come from
`hw_to_dataset_features`, which puts every scalar observation into the one `observation.state` vector and
every scalar action into `action` (images aside): it cannot write `observation.phase` or
`observation.hidden_state` as columns of their own. The robot therefore records them as named components
(the "raw" layout, `RAW_STATE_NAMES` / `RAW_ACTION_NAMES` in seq2seq_sim.py): observation.state = the 18
schema components + the hidden state (obj_x, obj_y, obj_yaw); action = the applied displacement + `phase` +
`success` (the env's success after that action: the only place the loop can store an outcome, since it
ends the episode before observing again). `seq2seq-dataset convert RAW --mapping
configs/mappings/seq2seq_sim_<task>.yaml` splits them into the schema's columns (dataset_tools/schema.py).
"""

from lerobot_seq2seq.devices.config_seq2seq_expert import Seq2SeqExpertConfig
from lerobot_seq2seq.devices.config_seq2seq_sim import Seq2SeqSimConfig

__all__ = ["Seq2SeqExpertConfig", "Seq2SeqSimConfig"]

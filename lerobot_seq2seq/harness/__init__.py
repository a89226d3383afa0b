"""The harness: the library the commands (`lerobot_seq2seq/scripts`), the RL baselines, the experiments and
the benchmarks share. The commands parse arguments and print; what they run lives here.

- `tasks`: a task name to its registry entry (`sim_envs.tasks`), with the one error for a name that is not
  a task; the task a recorded dataset is from.
- `rollout`: the `BatchPolicy` protocol, the seeded vector envs, the rollout loop, the expert and the
  touch-ablation policies, the held-out seed checks and the summary of episodes.
- `checkpoints`: loading a checkpoint folder (LeRobot, RL, or the expert) as a `BatchPolicy`.
- `evaluation`: one evaluation (`EvalConfig` -> `evaluate`), its outputs and the model card's row.
- `training`: the training configs of configs/ and training through `lerobot-train`.
- `dagger`: the DAgger collection loop (`run_dagger`: the policy explores and plans, the expert corrects
  failed skills, the policy is fine-tuned on the grown dataset), with its expert, learner and trainer
  plug-ins.

This package imports nothing heavy (no torch, no LeRobot) at import time, so that every command's `--help`
answers at once; the modules import those where a policy is loaded or trained.
"""

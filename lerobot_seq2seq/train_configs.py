"""The training configs of `configs/` (`lerobot-train --config_path=configs/<task>_<variant>.json`), defined
once here with the task as a parameter: every task of the registry that ships with the package gets every
variant, and the tasks' files differ only in the dataset. The files are generated from this module and
shipped as package data:

    python -m lerobot_seq2seq.train_configs          # rewrite lerobot_seq2seq/configs/<task>_<variant>.json

tests/policy/test_train_configs.py fails when a file is not what this module generates (edit here, then
regenerate). Each policy section holds only what differs from the policy's own defaults; what the
experiments change per row is in lerobot_seq2seq/variants.py (flags on top of one of these).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim_envs.tasks.registry import all_tasks

CONFIGS_DIR = Path(__file__).resolve().parent / "configs"

# Seq2Seq's training setting: the episode table's sizes (the tasks' explorations take up to 30 steps, their
# skills up to 40) and a warm-up + cosine decay over the 3,000 steps.
SEQ2SEQ: dict[str, Any] = {
    "type": "seq2seq", "device": "cpu", "push_to_hub": False, "max_exploration_steps": 30,
    "max_skill_steps": 40, "scheduler_warmup_steps": 100, "scheduler_decay_steps": 3000,
}  # fmt: skip
STATE_ONLY_INPUT = {"observation.state": {"type": "STATE", "shape": [18]}}  # LeRobot's models, state only


@dataclass(frozen=True)
class TrainConfig:
    """One variant's lerobot-train config: its policy section and its step budget (checkpoint at the end)."""

    variant: str  # the file is <task>_<variant>.json
    policy: dict[str, Any]
    steps: int
    common: dict[str, Any] = field(
        default_factory=lambda: {"batch_size": 32, "num_workers": 2, "log_freq": 100}
    )

    def for_task(self, task: str) -> dict[str, Any]:
        """The config for `task` (its dataset at data/<task>, as `seq2seq-dataset record --root` puts it)."""
        return {
            "dataset": {"repo_id": f"local/{task}", "root": f"data/{task}"},
            "policy": self.policy,
            "steps": self.steps,
            **self.common,
            "save_freq": self.steps,
            "seed": 1000,
            "output_dir": None,
            "trackio": {"enable": False},
        }


TRAIN_CONFIGS: tuple[TrainConfig, ...] = (
    TrainConfig("seq2seq", SEQ2SEQ, 3000),
    TrainConfig("seq2seq_oracle", {**SEQ2SEQ, "oracle_weight": 1.0}, 3000),  # Eq. 7
    TrainConfig("seq2seq_lstm", {**SEQ2SEQ, "backbone": "lstm"}, 3000),
    TrainConfig("bc_lstm", {"type": "bc_lstm", "device": "cpu", "push_to_hub": False, "history": 70}, 3000),
    # LeRobot's ACT and Diffusion on observation.state only (configuration_state_only), sized for the CPU
    TrainConfig(
        "act",
        {
            "type": "act_state",
            "device": "cpu",
            "push_to_hub": False,
            "input_features": STATE_ONLY_INPUT,
            "n_obs_steps": 1,
            "chunk_size": 20,
            "n_action_steps": 10,
            "dim_model": 128,
            "n_heads": 4,
            "dim_feedforward": 512,
            "n_encoder_layers": 2,
            "n_decoder_layers": 1,
            "n_vae_encoder_layers": 2,
            "latent_dim": 16,
            "optimizer_lr": 1e-4,
        },
        1500,
    ),
    TrainConfig(
        "diffusion",
        {
            "type": "diffusion_state",
            "device": "cpu",
            "push_to_hub": False,
            "input_features": STATE_ONLY_INPUT,
            "n_obs_steps": 32,
            "horizon": 48,
            "n_action_steps": 8,
            "drop_n_last_frames": 9,
            "down_dims": [32, 64, 128],
            "diffusion_step_embed_dim": 32,
            "noise_scheduler_type": "DDIM",
            "num_train_timesteps": 100,
            "num_inference_steps": 10,
            "scheduler_warmup_steps": 100,
        },
        1000,
    ),
)


def render(task: str, config: TrainConfig) -> str:
    """The file's text for `task`: JSON, two-space indent, a final newline."""
    return json.dumps(config.for_task(task), indent=2) + "\n"


def shipped_tasks() -> list[str]:
    """The registry's tasks that ship with the package (sim_envs/tasks), not those a caller registers."""
    return [s.name for s in all_tasks() if s.env_entry_point.startswith("sim_envs.")]


def expected_files() -> dict[str, str]:
    """{file name: text} of every config of every shipped task."""
    return {f"{t}_{c.variant}.json": render(t, c) for t in shipped_tasks() for c in TRAIN_CONFIGS}


def stale(directory: Path = CONFIGS_DIR) -> list[str]:
    """The config files under `directory` that differ from what this module generates, or are missing, or
    are there but not generated (the mappings/ subfolder is not a training config)."""
    want = expected_files()
    have = {p.name for p in directory.glob("*.json")}
    out = [
        n for n, text in want.items() if not (directory / n).is_file() or (directory / n).read_text() != text
    ]
    return sorted(out + [f"{n} (not generated)" for n in have - set(want)])


def write(directory: Path = CONFIGS_DIR) -> list[Path]:
    """Write every generated config into `directory`; returns the files written."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in expected_files().items():
        (directory / name).write_text(text)
        written.append(directory / name)
    return written


def main() -> int:
    for path in write():
        print(f"wrote {path}")
    extra = [n for n in stale() if n.endswith("(not generated)")]
    if extra:
        print("not generated, left alone: " + ", ".join(extra), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

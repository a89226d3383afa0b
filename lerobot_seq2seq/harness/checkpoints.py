"""Policy loading: a checkpoint folder to a policy the harness drives.

`load_policy(path, env)` is the one entry point: it returns a `BatchPolicy` (harness.rollout) for a LeRobot
checkpoint (`LeRobotPolicy`), an RL baseline's checkpoint (a folder with `rl_agent.json`:
lerobot_seq2seq.baselines.policy.RLPolicy), or "expert" (the task's scripted pair, `ExpertPolicy`). Under
the LeRobot one lies `load_checkpoint`, the one low-level loader of a LeRobot checkpoint (policy,
processors and the statistics of the hidden state, `LoadedPolicy`), which replay, selection and the
experiments use when they need the model itself. `training_dataset_root` reads the dataset a checkpoint was
trained on.

torch and LeRobot take seconds to import: they are imported where a checkpoint is loaded or run, never at
this module's import, so that every command's --help answers at once (tests/test_cli_startup.py); those
imports carry `noqa: PLC0415`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from dataset_tools import schema
from lerobot_seq2seq.harness.rollout import (
    EXPERT,
    BatchPolicy,
    EvalError,
    ExpertPolicy,
    make_env_config,
    override_config,
)
from lerobot_seq2seq.harness.tasks import task_spec

RL_MARKER: Final = "rl_agent.json"  # the file that makes a folder an RL checkpoint (baselines/policy.py)


class CheckpointError(ValueError):
    """A folder that is not a checkpoint, or one made for something else; the message says what to pass."""


def is_rl_checkpoint(path: str | Path) -> bool:
    """Whether `path` is an RL baseline's checkpoint folder (seq2seq-rl writes `rl_agent.json` last)."""
    return (Path(path) / RL_MARKER).is_file()


def training_dataset_root(policy_path: str | Path) -> Path | None:
    """The dataset a checkpoint was trained on, from its `train_config.json` (lerobot-train writes it beside
    config.json): `dataset.root`, else `$HF_LEROBOT_HOME/<dataset.repo_id>`. None when unknown."""
    path = Path(policy_path) / "train_config.json"
    if not path.is_file():
        return None
    ds = json.loads(path.read_text()).get("dataset") or {}
    if ds.get("root"):
        return Path(ds["root"])
    if ds.get("repo_id"):
        from lerobot.utils.constants import HF_LEROBOT_HOME  # noqa: PLC0415  LeRobot: see the docstring

        return Path(HF_LEROBOT_HOME) / str(ds["repo_id"])
    return None


@dataclass
class LoadedPolicy:
    """A LeRobot checkpoint's policy (eval mode), its pre- and postprocessor, and the statistics its
    normaliser holds for the hidden state e (to read a Seq2Seq-Oracle belief as a pose)."""

    policy: Any
    pre: Any
    post: Any
    hidden_stats: tuple[np.ndarray, np.ndarray] | None  # mean (3,), std + eps (3,) of e

    @property
    def oracle(self) -> bool:
        cfg = self.policy.config
        return float(getattr(cfg, "oracle_weight", 0.0)) > 0

    def unstandardise(self, z: np.ndarray) -> np.ndarray | None:
        """Beliefs (..., Z) -> the pose estimate (x m, y m, yaw rad) (..., 3): z itself (Z = 3) or the oracle
        head of a wider belief (Seq2Seq.estimate), un-standardised; None without statistics."""
        model = getattr(self.policy, "model", None)
        if model is not None and z.shape[-1] != schema.HIDDEN_DIM and hasattr(model, "estimate"):
            import torch  # noqa: PLC0415  see the module docstring

            with torch.no_grad():
                device = next(model.parameters()).device
                z = model.estimate(torch.as_tensor(z, dtype=torch.float32, device=device)).cpu().numpy()
        if self.hidden_stats is None or z.shape[-1] != schema.HIDDEN_DIM:
            return None
        mean, scale = self.hidden_stats
        return z * scale + mean


def load_checkpoint(
    path: str | Path,
    device: str = "cpu",
    overrides: dict[str, Any] | None = None,
    env_name: str | None = None,
) -> LoadedPolicy:
    """Load the LeRobot checkpoint folder `path` (its policy type registered by our plugin) with its
    processors, on `device`, with the run-time settings `overrides` (validated, `override_config`). With
    `env_name`, as lerobot-eval loads it (make_policy with the task's EnvConfig, which checks the policy's
    features against the env); without, from the checkpoint alone (a recorded episode of any dataset)."""
    # LeRobot and torch: see the module docstring
    from lerobot.configs.policies import PreTrainedConfig  # noqa: PLC0415
    from lerobot.policies.factory import (  # noqa: PLC0415
        get_policy_class,
        make_policy,
        make_pre_post_processors,
    )
    from lerobot.processor.normalize_processor import NormalizerProcessorStep  # noqa: PLC0415

    import lerobot_policy_seq2seq  # noqa: F401, PLC0415  registers the policy types and the env configs

    path = Path(path)
    if not (path / "config.json").is_file():
        raise CheckpointError(
            f"{path} has no config.json: expected a LeRobot checkpoint folder "
            "(e.g. outputs/train/<run>/checkpoints/last/pretrained_model)"
        )
    cfg = PreTrainedConfig.from_pretrained(str(path))
    if overrides:
        cfg = override_config(cfg, overrides)
    cfg.device = device
    if env_name is not None:
        cfg.pretrained_path = path
        policy = make_policy(cfg=cfg, env_cfg=make_env_config(env_name))
    else:
        policy = get_policy_class(cfg.type).from_pretrained(str(path), config=cfg)
    policy.eval()
    pre, post = make_pre_post_processors(
        policy_cfg=cfg,
        pretrained_path=str(path),
        preprocessor_overrides={"device_processor": {"device": device}},
    )
    stats = None
    for step in pre.steps:
        if isinstance(step, NormalizerProcessorStep) and schema.HIDDEN_STATE in (step.stats or {}):
            s = step.stats[schema.HIDDEN_STATE]
            mean = np.asarray(s["mean"], dtype=np.float64).reshape(-1)
            scale = np.asarray(s["std"], dtype=np.float64).reshape(-1) + float(step.eps)
            stats = (mean, scale)
    return LoadedPolicy(policy, pre, post, stats)


class LeRobotPolicy:
    """A LeRobot checkpoint as a `BatchPolicy`: loaded as lerobot-eval loads it (`load_checkpoint` with the
    task's env config, processors from the checkpoint), fed the same batch: {observation.state (B, 18)
    float32, task}."""

    def __init__(
        self,
        path: str | Path,
        env_name: str,
        device: str = "cpu",
        overrides: dict[str, Any] | None = None,
    ) -> None:
        self.overrides: dict[str, Any] = dict(overrides or {})  # the run-time settings it was built with
        self.loaded = load_checkpoint(path, device, self.overrides, env_name)
        self.policy, self.pre, self.post = self.loaded.policy, self.loaded.pre, self.loaded.post
        self.task = task_spec(env_name).task  # the task string of the recordings
        self.name = f"{self.policy.config.type}:{Path(path)}"

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        # As lerobot-eval's rollout: the processors too (a step may latch per-episode state).
        self.policy.reset()
        self.pre.reset()
        self.post.reset()

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        # torch and LeRobot: see the module docstring
        import torch  # noqa: PLC0415
        from lerobot.processor import (  # noqa: PLC0415
            policy_output_to_transition,
            transition_to_policy_action,
        )

        batch = {
            schema.OBS_STATE: torch.from_numpy(np.asarray(obs, dtype=np.float32)),  # (B, 18)
            "task": [self.task] * obs.shape[0],
        }
        batch = self.pre(batch)
        with torch.inference_mode():
            # A bare action or a PolicyOutput (LeRobot 0.7): the action (B, 6) either way.
            output = self.policy.select_action(batch)
            action = transition_to_policy_action(policy_output_to_transition(output))
        action = self.post(action)
        return np.asarray(action.to("cpu").numpy(), dtype=np.float32)  # (B, 6)


def load_policy(
    path: str | Path,
    env_name: str,
    device: str = "cpu",
    overrides: dict[str, Any] | None = None,
) -> BatchPolicy:
    """The policy of `path` on task `env_name` as a `BatchPolicy`: "expert" (the task's scripted pair), an
    RL baseline's checkpoint (`rl_agent.json`), or a LeRobot checkpoint (with the run-time settings
    `overrides`, which only a LeRobot checkpoint takes); a CheckpointError for a folder that is none of
    these."""
    if str(path) == EXPERT:
        if overrides:
            raise EvalError("--policy.set applies to a LeRobot checkpoint, not to the expert")
        return ExpertPolicy(env_name)
    if is_rl_checkpoint(path):
        # torch and stable-baselines3 (SAC-MDP) stay in the RL baselines' own modules, imported only here
        from lerobot_seq2seq.baselines.policy import RLPolicy, load_agent  # noqa: PLC0415

        policy = RLPolicy(load_agent(path), env_name)
        if overrides:
            raise EvalError(f"--policy.set applies to a LeRobot checkpoint, not to {type(policy).__name__}")
        return policy
    return LeRobotPolicy(path, env_name, device, overrides)

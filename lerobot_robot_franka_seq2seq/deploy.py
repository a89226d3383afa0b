"""seq2seq-franka-deploy: run a Seq2Seq checkpoint on the Franka, episode by episode, and write a record of
each like the simulator's evaluation (`seq2seq-eval`'s eval_info.json).

One episode: home (`--robot.home_position`, before every episode: lerobot-rollout has no per-episode hook
for a real robot), hold and tare, `policy.reset()`, then at the dataset's fps observation -> preprocessor ->
`select_action` -> postprocessor -> `send_action`: the policy's own homing to its exploration's start pose
(`Seq2SeqConfig.homing`), the exploration from its bank, the plan (made once), the skill; the episode stops
`settle_steps` after the plan's last step (or at `max_seconds`), the arm holding its last target. Then the
operator's key says whether it succeeded. A safety stop ends the episode as a failure with its reason (the
robot is recovered only with `--recover-between-episodes`, default off: a person should look first).

Outputs in `--output-dir`: `deploy_info.json`: a summary (success rate with its Wilson 95% interval,
contact forces) and one row per episode: success, steps, homing steps, the step of planning, the plan
(via-points relative to the exploration's start, (M, 6), and its length), the wrench (T, 6, N and N m,
base frame), mean and peak |f|, and why it stopped.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import draccus
import numpy as np
import torch
from lerobot.processor import policy_output_to_transition, transition_to_policy_action

from dataset_tools import schema
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import FrankaSeq2SeqConfig
from lerobot_robot_franka_seq2seq.franka_seq2seq import (
    ACTION_KEYS,
    OBS_KEYS,
    FrankaSeq2Seq,
    RobotStoppedError,
)
from lerobot_robot_franka_seq2seq.safety import SafetyLimitError
from lerobot_seq2seq.harness.checkpoints import CheckpointError, load_checkpoint
from lerobot_seq2seq.scripts.stats import SuccessRate, json_safe, mean_or_nan

logger = logging.getLogger(__name__)


class Judge(Protocol):
    """The operator's verdict on an episode."""

    def __call__(self, episode_index: int) -> bool: ...


def keyboard_judge(episode_index: int) -> bool:
    while True:
        answer = input(f"episode {episode_index}: success? [y/n] ").strip().lower()
        if answer in ("y", "n"):
            return answer == "y"


@dataclass
class DeployedEpisode:
    episode_index: int
    success: bool
    steps: int
    homing_steps: int | None  # steps the policy servoed to its exploration's start pose
    planned_at_step: int | None  # 1-based control step on which the plan was made (after the exploration)
    plan: list[list[float]] | None  # (M, 6) via-points relative to the exploration's start
    plan_length: int | None
    wrench: list[list[float]]  # (T, 6) N, N m, base frame
    mean_contact_force: float  # N, mean |f| over the steps
    peak_contact_force: float  # N
    stop_reason: str  # "plan done", "time limit", or the safety stop's message


class DeployedPolicy:
    """A LeRobot checkpoint and its processors (harness.checkpoints.load_checkpoint), fed
    {observation.state (1, 18), task} as seq2seq-eval does."""

    def __init__(self, path: str | Path, task: str, device: str = "cpu") -> None:
        try:
            loaded = load_checkpoint(path, device)
        except CheckpointError as exc:
            raise FileNotFoundError(f"--policy_path: {exc}") from None
        self.policy, self.pre, self.post = loaded.policy, loaded.pre, loaded.post
        self.task = task

    def reset(self) -> None:
        self.policy.reset()
        self.pre.reset()
        self.post.reset()

    def act(self, state: np.ndarray) -> np.ndarray:
        batch = {
            schema.OBS_STATE: torch.from_numpy(state.reshape(1, -1).astype(np.float32)),
            "task": [self.task],
        }
        batch = self.pre(batch)
        with torch.inference_mode():
            output = self.policy.select_action(batch)
            action = transition_to_policy_action(policy_output_to_transition(output))
        return np.asarray(self.post(action).to("cpu").numpy(), dtype=np.float64).reshape(schema.ACTION_DIM)


def run_episode(
    robot: FrankaSeq2Seq,
    policy: DeployedPolicy,
    episode_index: int,
    max_steps: int,
    settle_steps: int,
    judge: Judge,
    pace: bool = True,
) -> DeployedEpisode:
    if robot.config.home_position is not None:
        robot.home()
    robot.start_episode()
    policy.reset()
    dt = 1.0 / robot.config.fps
    wrench: list[np.ndarray] = []
    plan_step: int | None = None
    stop_reason = "time limit"
    t_next = time.monotonic()
    steps = 0
    try:
        for steps in range(1, max_steps + 1):
            obs = robot.get_observation()
            state = np.array([obs[k] for k in OBS_KEYS])  # (18,)
            wrench.append(state[schema.WRENCH_SLICE])
            action = policy.act(state)
            robot.send_action({k: float(v) for k, v in zip(ACTION_KEYS, action, strict=True)})
            planned = getattr(policy.policy, "planned_lengths", None)
            if plan_step is None and planned is not None:
                plan_step = steps
            if (
                plan_step is not None
                and planned is not None
                and steps >= plan_step + int(planned[0]) + settle_steps
            ):
                stop_reason = "plan done"
                break
            if pace:
                t_next += dt
                time.sleep(max(0.0, t_next - time.monotonic()))
    except (SafetyLimitError, RobotStoppedError) as exc:
        stop_reason = str(exc)
        logger.error("episode %d stopped: %s", episode_index, exc)
    p = policy.policy
    viapoints, lengths = getattr(p, "planned_viapoints", None), getattr(p, "planned_lengths", None)
    homing = getattr(p, "homing_steps", None)
    plan_len = int(lengths[0]) if lengths is not None else None
    forces = np.linalg.norm(np.asarray(wrench)[:, :3], axis=1) if wrench else np.zeros(0)
    success = judge(episode_index) if stop_reason == "plan done" else False
    return DeployedEpisode(
        episode_index=episode_index,
        success=bool(success),
        steps=steps,
        homing_steps=int(homing[0]) if homing is not None else None,
        planned_at_step=plan_step,
        plan=viapoints[0, :plan_len].tolist() if viapoints is not None and plan_len is not None else None,
        plan_length=plan_len,
        wrench=np.asarray(wrench).tolist(),
        mean_contact_force=mean_or_nan(forces.tolist()),
        peak_contact_force=float(forces.max()) if forces.size else float("nan"),
        stop_reason=stop_reason,
    )


@dataclass
class DeployConfig:
    policy_path: Path
    output_dir: Path
    robot: FrankaSeq2SeqConfig = field(default_factory=FrankaSeq2SeqConfig)
    episodes: int = 1
    task: str = schema.DEFAULT_TASK
    max_seconds: float = 30.0
    settle_steps: int = 5
    device: str = "cpu"
    recover_between_episodes: bool = False

    def __post_init__(self) -> None:
        p = []
        if self.episodes < 1:
            p.append(f"episodes is {self.episodes}, expected >= 1")
        if not self.max_seconds > 0:
            p.append(f"max_seconds is {self.max_seconds}, expected > 0")
        if self.settle_steps < 0:
            p.append(f"settle_steps is {self.settle_steps}, expected >= 0")
        if p:
            raise ValueError("invalid DeployConfig: " + "; ".join(p))


def deploy(
    cfg: DeployConfig, robot: FrankaSeq2Seq | None = None, judge: Judge = keyboard_judge, pace: bool = True
) -> dict[str, Any]:
    """Run cfg.episodes episodes and write deploy_info.json; the robot is connected here unless given."""
    policy = DeployedPolicy(cfg.policy_path, cfg.task, cfg.device)
    own = robot is None
    robot = robot or FrankaSeq2Seq(cfg.robot)
    if not robot.is_connected:
        robot.connect()
    rows: list[DeployedEpisode] = []
    try:
        for i in range(cfg.episodes):
            if robot.stopped_reason is not None:
                if not cfg.recover_between_episodes:
                    logger.error("the robot is stopped (%s): no more episodes", robot.stopped_reason)
                    break
                robot.recover()
            rows.append(
                run_episode(
                    robot, policy, i, round(cfg.max_seconds * robot.config.fps), cfg.settle_steps, judge, pace
                )
            )
    finally:
        if own:
            robot.disconnect()
    n, k = len(rows), sum(r.success for r in rows)
    sr = SuccessRate.of(k, n) if n else None
    out = {
        "policy": str(cfg.policy_path),
        "robot": robot.name,
        "wrench_source": robot.config.wrench.source,
        "n_episodes": n,
        "successes": k,
        "success_rate": sr.rate if sr else None,
        "ci95_low": sr.low if sr else None,
        "ci95_high": sr.high if sr else None,
        "summary": f"success {sr}" if sr else "no episodes",
        "mean_contact_force": mean_or_nan([r.mean_contact_force for r in rows]),
        "max_peak_contact_force": max((r.peak_contact_force for r in rows), default=float("nan")),
        "episodes": [asdict(r) for r in rows],
    }
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    (cfg.output_dir / "deploy_info.json").write_text(json.dumps(json_safe(out), indent=2))
    return out


def main(argv: list[str] | None = None) -> int:
    """seq2seq-franka-deploy --policy_path CKPT --output_dir DIR --episodes 5 --robot.robot_ip=IP"""
    cfg = draccus.parse(DeployConfig, args=argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # lerobot set one up
    out = deploy(cfg)
    print(f"{out['summary']}; wrote {cfg.output_dir / 'deploy_info.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Kinesthetic demonstrations on the Franka, written as a lerobot-seq2seq dataset (`seq2seq-franka-record`).

One episode: the operator puts the arm at the start pose and marks `start` (the arm is held, the wrench is
tared with the hands off), the arm goes to zero stiffness and the operator explores; `skill` marks the
switch from exploration to skill, `end` ends it (`abort` drops it). Frames are read at the dataset's fps
with every measured safety limit armed. The actions are what docs/dataset-format.md requires of a commanded
pose: during guiding the commanded target is the measured pose, c_t = pose_{t+1} (where the hand took the
arm in step t), so a_t = pose_{t+1} - pose_t and a_{T-1} = 0; cumsum(a) is the pose relative to the start,
as in the simulator. An episode with a step above the policy's max_action_step (guided too fast for the
fps) is refused, named and not counted; so is one without both parts.

Why not lerobot-record: LeRobot 0.7.1 builds `observation.state` from every float a robot reports, so a
phase flag would become a 19th state component instead of `observation.phase`, and its loop stores the
action of frame t before pose_{t+1} is measured. Both are what this dataset format defines; the recorder
writes through `dataset_tools.writer.EpisodeWriter` (LeRobot's own `save_episode`), and `seq2seq-dataset
validate` checks the result.
"""

from __future__ import annotations

import logging
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, Protocol

import draccus
import numpy as np

from dataset_tools import schema
from dataset_tools.episode import Episode
from dataset_tools.writer import EpisodeWriter, check_target
from lerobot_robot_franka_seq2seq.config_franka_seq2seq import FrankaSeq2SeqConfig
from lerobot_robot_franka_seq2seq.franka_seq2seq import OBS_KEYS, FrankaSeq2Seq

logger = logging.getLogger(__name__)

EVENTS: Final = ("start", "skill", "end", "abort", "quit")


class PhaseMarker(Protocol):
    """The operator's key, pedal or button: `poll()` returns one of EVENTS or None, without blocking."""

    def poll(self) -> str | None: ...

    def close(self) -> None: ...


class KeyboardMarker:
    """Keys on the terminal, one line each (a USB pedal that types a key works the same): Enter = the next
    event in start -> skill -> end; `a` + Enter = abort the episode; `q` + Enter or end of input (Ctrl-D)
    = quit, keeping the episodes saved so far."""

    def __init__(self) -> None:
        self._lines: queue.Queue[str] = queue.Queue()
        self._next = 0
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in sys.stdin:
            self._lines.put(line.strip().lower())
        self._lines.put("q")

    def poll(self) -> str | None:
        try:
            line = self._lines.get_nowait()
        except queue.Empty:
            return None
        if line == "q":
            return "quit"
        if line == "a":
            self._next = 0
            return "abort"
        event = ("start", "skill", "end")[self._next]
        self._next = (self._next + 1) % 3
        return event

    def close(self) -> None:
        return None  # the reader thread is a daemon blocked on stdin


class ScriptedMarker:
    """Events at given poll counts, for tests and dry runs: {poll index: event}."""

    def __init__(self, events: dict[int, str]) -> None:
        bad = {k: v for k, v in events.items() if v not in EVENTS}
        if bad:
            raise ValueError(f"unknown marker events {bad}, expected one of {EVENTS}")
        self.events = dict(events)
        self.polls = 0

    def poll(self) -> str | None:
        event = self.events.get(self.polls)
        self.polls += 1
        return event

    def close(self) -> None:
        return None


class EpisodeRefusedError(ValueError):
    """A recorded episode that the dataset format does not accept; the message says why and what to do."""


def episode_from_states(
    states: np.ndarray, phases: np.ndarray, max_action_step: tuple[float, ...], source: str
) -> Episode:
    """The dataset episode of guided frames: actions from the measured poses (module docstring)."""
    states = np.asarray(states, dtype=np.float32)  # (T, 18)
    phases = np.asarray(phases, dtype=np.float32).reshape(-1)  # (T,)
    n_skill = int(np.count_nonzero(phases == schema.PHASE_SKILL))
    if n_skill == 0 or n_skill == len(phases):
        raise EpisodeRefusedError(
            f"{source}: {len(phases) - n_skill} exploration and {n_skill} skill frames, expected both parts: "
            "mark `skill` after the exploration and `end` after the skill"
        )
    poses = states[:, schema.POSE_SLICE].astype(np.float64)  # (T, 6)
    actions = np.zeros_like(poses)  # (T, 6)
    actions[:-1] = poses[1:] - poses[:-1]  # a_t = pose_{t+1} - pose_t; the last target stays
    bound = np.asarray(max_action_step)
    over = np.argwhere(np.abs(actions) > bound)
    if over.size:
        t, i = (int(v) for v in over[0])
        raise EpisodeRefusedError(
            f"{source}: frame {t} moved {actions[t, i]:.4g} {schema.ACTION_UNITS[i]} in "
            f"{schema.ACTION_NAMES[i]} in one step, above the policy's per-step bound {bound[i]:.4g} "
            f"({len(over)} such steps): guide the arm more slowly"
        )
    return Episode(
        states=states,
        actions=actions.astype(np.float32),
        phases=phases,
        hidden_state=None,
        source=source,
        extra={"wrench_frame": "base"},
    )


class QuitRecording(Exception):  # noqa: N818  (a request, not an error)
    """The operator asked to stop recording."""


def record_episode(
    robot: FrankaSeq2Seq, marker: PhaseMarker, max_frames: int, pace: bool = True, source: str = "franka"
) -> Episode | None:
    """Wait for `start`, then record guided frames until `end` (None on `abort`; QuitRecording on `quit`)."""
    dt = 1.0 / robot.config.fps
    while (event := marker.poll()) != "start":
        if pace:
            time.sleep(0.01)
        if event == "abort":
            return None
        if event == "quit":
            raise QuitRecording
    robot.start_episode()  # hold, tare with the hands off
    robot.start_guiding()
    states: list[np.ndarray] = []
    phases: list[float] = []
    phase = schema.PHASE_EXPLORATION
    try:
        t_next = time.monotonic()
        while len(states) < max_frames:
            obs = robot.get_observation()  # every measured limit armed
            event = marker.poll()
            if event in ("abort", "quit"):
                logger.info("episode aborted by the operator")
                if event == "quit":
                    raise QuitRecording
                return None
            if event == "skill":
                phase = schema.PHASE_SKILL
            states.append(np.array([obs[k] for k in OBS_KEYS], dtype=np.float32))
            phases.append(phase)
            if event == "end":
                break
            if pace:
                t_next += dt
                time.sleep(max(0.0, t_next - time.monotonic()))
        else:
            logger.warning("episode reached %d frames without `end`: stored as it is", max_frames)
    finally:
        robot.start_episode()  # hold the arm again
    return episode_from_states(
        np.stack(states), np.asarray(phases), robot.config.safety.max_action_step, source
    )


def record_kinesthetic(
    robot: FrankaSeq2Seq,
    marker: PhaseMarker,
    root: str | Path,
    episodes: int,
    task: str = schema.DEFAULT_TASK,
    repo_id: str = "local/franka_kinesthetic",
    max_frames: int = 600,
    pace: bool = True,
) -> Path:
    """Record `episodes` accepted demonstrations into a new dataset at `root` (fewer on `quit`); one
    checkpoint per episode, so a crash keeps the episodes already recorded (`EpisodeWriter`)."""
    root = Path(root)
    check_target(root.absolute(), overwrite=False)
    info = {
        "format_version": schema.FORMAT_VERSION,
        "created_by": "lerobot_robot_franka_seq2seq.kinesthetic",
        "robot": robot.name,
        "robot_ip": robot.config.robot_ip,
        "reference_quaternion": [float(v) for v in robot.q_ref],
        "wrench_source": robot.config.wrench.source,
        "wrench_frame": robot.wrench_source.frame,
    }
    refused = 0
    writer = EpisodeWriter(root, fps=robot.config.fps, task=task, repo_id=repo_id, with_hidden_state=False)
    attempt = 0
    while writer.num_episodes < episodes:
        logger.info(
            "episode %d/%d: put the arm at the start pose, then `start`", writer.num_episodes + 1, episodes
        )
        try:
            ep = record_episode(robot, marker, max_frames, pace, source=f"franka:kinesthetic:{attempt}")
        except EpisodeRefusedError as exc:
            logger.error("episode refused, not counted: %s", exc)
            refused += 1
            ep = None
        except QuitRecording:
            logger.warning("quit: %d of %d episodes recorded", writer.num_episodes, episodes)
            break
        attempt += 1
        if ep is not None:
            writer.add(ep)
            writer.checkpoint({**info, "refused_episodes": refused})
            logger.info(
                "saved episode %d (%d exploration, %d skill frames)",
                writer.num_episodes - 1,
                ep.n_exploration,
                ep.n_skill,
            )
    writer.close({**info, "refused_episodes": refused})
    return root


@dataclass
class RecordConfig:
    root: Path
    robot: FrankaSeq2SeqConfig = field(default_factory=FrankaSeq2SeqConfig)
    episodes: int = 5
    task: str = schema.DEFAULT_TASK
    repo_id: str = "local/franka_kinesthetic"
    max_seconds: float = 60.0

    def __post_init__(self) -> None:
        p = []
        if self.episodes < 1:
            p.append(f"episodes is {self.episodes}, expected >= 1")
        if not self.max_seconds > 0:
            p.append(f"max_seconds is {self.max_seconds}, expected > 0")
        if p:
            raise ValueError("invalid RecordConfig: " + "; ".join(p))


def main(argv: list[str] | None = None) -> int:
    """seq2seq-franka-record --root data/real_door --episodes 5 --robot.robot_ip=172.16.0.2 [...]"""
    cfg = draccus.parse(RecordConfig, args=argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # lerobot set one up
    robot = FrankaSeq2Seq(cfg.robot)
    marker = KeyboardMarker()
    print("keys (then Enter): Enter = start / skill / end in turn, a = abort the episode", flush=True)
    robot.connect()
    try:
        root = record_kinesthetic(
            robot,
            marker,
            cfg.root,
            cfg.episodes,
            cfg.task,
            cfg.repo_id,
            round(cfg.max_seconds * cfg.robot.fps),
        )
    finally:
        robot.disconnect()
        marker.close()
    print(f"wrote {root}: check it with `seq2seq-dataset validate {root}`")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

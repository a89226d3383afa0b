"""Roll out the sim experts into a dataset, resumably, with flat memory.

Episodes stream into `<root>.partial/` (beside the target), one at a time, through `writer.EpisodeWriter`,
which checkpoints every `checkpoint_every` kept episodes (LeRobot finalize + sidecars + the recording's state,
`RecordState`, in one checkpoint record): a Ctrl-C checkpoints what is saved (every saved episode loadable by
`LeRobotDataset(root=<root>.partial)`), a kill loses at most the episodes since the last checkpoint (the next
`--resume` rolls the folder back to it and redoes their seeds), and `--resume` continues with the next seed.
When all episodes are in, the partial folder is renamed to `<root>`: nothing is read back or rewritten.

Attempt k uses seed `seed + k`. Failed expert episodes are left out (their seeds are skipped, and counted
in the dataset sidecar) unless `keep_failed`, which keeps them with `success: false` in the episode sidecar.

`randomize` records under a sensor / dynamics randomization level (sim_envs.randomization: "off",
"realistic", or factors such as "bias,latency"): the observations are what the perturbed sensor gave, the
hidden states the same as without it for the same seeds. The level is stored in the dataset sidecar
(`meta/seq2seq_info.json`, "randomize") and `--resume` refuses a different one.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from dataset_tools import schema
from dataset_tools.episode import as_episode, episode_problems
from dataset_tools.writer import EpisodeWriter, check_target, checkpoint_extra, restore_checkpoint
from lerobot_seq2seq.harness.tasks import task_spec
from sim_envs.experts import run_expert_episode
from sim_envs.randomization import parse as parse_randomization
from sim_envs.tasks import task_of_env

CHECKPOINT_EVERY = 50  # kept episodes between checkpoints: few data files, little lost to a kill
IMAGE_KEY = "observation.images.front"
logger = logging.getLogger(__name__)


class RecordError(RuntimeError):
    pass


def randomization_level(randomize: str | None) -> str:
    """The name of randomization level `randomize` ("off", "realistic", "bias,latency", ...); a RecordError
    naming the allowed factors for an unknown one."""
    if randomize is None or randomize.strip() in ("", "off"):
        return "off"
    try:
        return parse_randomization(randomize).name
    except ValueError as exc:
        raise RecordError(f"--randomize: {exc}") from None


def same_randomization(a: str, b: str) -> bool:
    """Whether two level names perturb alike ("bias,noise" is "noise,bias"; "realistic" is every factor)."""
    if a == b:
        return True
    return parse_randomization(a) == parse_randomization(b)


def make_env(name: str, render: bool = False, randomize: str = "off") -> Any:
    """The task's Box-observation env (rendering RGB frames with `render`), randomized at level
    `randomize` (sim_envs.randomization; "off": none)."""
    spec = task_spec(name)
    kwargs: dict[str, Any] = {"randomization": randomization_level(randomize)}
    if render:
        kwargs["render_mode"] = "rgb_array"
    return spec.make_env(**kwargs)


def _env_randomization(env: Any) -> str:
    """The randomization level of a caller's env ("off" for an env without one, e.g. a stand-in)."""
    r = getattr(getattr(env, "unwrapped", env), "randomization", None)
    return "off" if r is None else str(r.name)


def _task_string(env: Any) -> str:
    try:
        return task_of_env(env).task
    except KeyError:
        return schema.DEFAULT_TASK


def default_expert() -> Callable[..., Any]:
    """The task's scripted exploration then its oracle skill (sim_envs.experts.run_expert_episode)."""
    return run_expert_episode


class FrameGrabber:
    """Wraps an env so every reset/step also keeps `env.render()`: the camera for the optional video."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.frames: list[np.ndarray] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        out = self.env.reset(*args, **kwargs)
        self.frames = [np.asarray(self.env.render()).copy()]
        return out

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.frames.append(np.asarray(self.env.render()).copy())
        return out


@dataclass
class RecordState:
    """What a recording was started with and how far it got, saved with every checkpoint."""

    env: str
    seed: int
    keep_failed: bool
    videos: bool
    attempts: int = 0
    failed: int = 0
    randomize: str = "off"  # the randomization level (checkpoints from before the option: off)


def partial_path(root: Path) -> Path:
    return root.parent / f"{root.name}.partial"


def _saved_state(partial: Path) -> RecordState | None:
    """The state of the last checkpoint of the recording in `partial` (None: none was made)."""
    saved = checkpoint_extra(partial).get("record")
    return None if saved is None else RecordState(**saved)


def record(
    env_name: str,
    episodes: int,
    root: str | Path,
    seed: int = 0,
    resume: bool = False,
    overwrite: bool = False,
    keep_failed: bool = False,
    videos: bool = False,
    max_attempts: int | None = None,
    repo_id: str | None = None,
    progress: bool = True,
    expert: Callable[..., Any] | None = None,
    env: Any = None,
    checkpoint_every: int = CHECKPOINT_EVERY,
    randomize: str = "off",
) -> Path:
    """Record `episodes` kept expert episodes of `env_name` into `root`. `expert`/`env` override the sim
    (a caller's env must be randomized at `randomize` itself); `checkpoint_every`: kept episodes between
    checkpoints (1 with `videos`); `randomize`: the randomization level (sim_envs.randomization)."""
    root = Path(root).absolute()
    partial = partial_path(root)
    repo_id = repo_id or f"local/{root.name}"
    max_attempts = max_attempts if max_attempts is not None else 3 * episodes + 10
    if episodes < 1:
        raise RecordError(f"--episodes {episodes}, expected >= 1")
    if checkpoint_every < 1:
        raise RecordError(f"--checkpoint-every {checkpoint_every}, expected >= 1")
    level = randomization_level(randomize)
    if env is not None and not same_randomization(_env_randomization(env), level):
        raise RecordError(
            f"--randomize {level!r}, but the env passed to record is randomized {_env_randomization(env)!r}: "
            f"make it with randomization={level!r}, or pass randomize={_env_randomization(env)!r}"
        )
    if videos:  # LeRobot may append to a video file in place: only a checkpoint per episode is safe
        checkpoint_every = 1
    mine = RecordState(env_name, seed, keep_failed, videos, randomize=level)
    if resume:
        st = _saved_state(partial) if partial.is_dir() else None
        if st is None:
            if root.exists() and not partial.exists():
                where = f"{root} is complete"
            elif partial.exists():
                where = f"the interrupted recording at {partial} saved no episode yet"
            else:
                where = f"no interrupted recording at {partial}"
            raise RecordError(
                f"nothing to resume: {where}; run without --resume (with --overwrite to replace what is "
                "there) to start a recording"
            )
        for k in ("env", "seed", "keep_failed", "videos", "randomize"):
            theirs, ours = getattr(st, k), getattr(mine, k)
            if not (same_randomization(theirs, ours) if k == "randomize" else theirs == ours):
                raise RecordError(
                    f"--resume with {k}={ours!r}, but the interrupted recording at {partial} used "
                    f"{k}={theirs!r}: pass the same options"
                )
        check_target(root, overwrite)
    else:
        check_target(root, overwrite)
        if partial.exists():
            if not overwrite:
                raise RecordError(
                    f"an interrupted recording exists at {partial}: pass --resume to continue it, "
                    "or --overwrite to start over"
                )
            shutil.rmtree(partial)
        st = mine

    if env is None:
        task = task_spec(env_name).task
        env = make_env(env_name, render=videos, randomize=level)
    else:  # a caller's env: its task's string when it is a registered task's env
        task = _task_string(env)
    if expert is None:
        expert = default_expert()
    grab = FrameGrabber(env) if videos else None
    writer: EpisodeWriter | None = None
    partial_info = {"created_by": "record (partial)", "env": env_name, "randomize": level}

    def open_writer(first_frame: np.ndarray | None) -> EpisodeWriter:
        extra_features = None
        if first_frame is not None:
            extra_features = {
                IMAGE_KEY: {
                    "dtype": "video",
                    "shape": tuple(first_frame.shape),
                    "names": ["height", "width", "channels"],
                }
            }
        return EpisodeWriter(
            partial,
            fps=schema.DEFAULT_FPS,
            task=task,
            repo_id=repo_id,
            with_hidden_state=True,
            extra_features=extra_features,
            use_videos=videos,
        )

    def checkpoint(w: EpisodeWriter) -> None:
        w.checkpoint(partial_info, extra={"record": asdict(st)})

    if partial.exists():  # resuming: the writer rolls back whatever came after the last checkpoint
        writer = open_writer(None)
    kept = writer.num_episodes if writer else 0
    since_checkpoint = 0
    bar = None
    if progress:
        bar = tqdm(total=episodes, initial=min(kept, episodes), desc=f"record {env_name}", unit="ep")
    saving = False  # True while LeRobot writes an episode: an interruption there leaves it half-written
    try:
        while kept < episodes:
            if st.attempts >= max_attempts:
                raise RecordError(
                    f"only {kept} of {episodes} episodes after {st.attempts} attempts "
                    f"({st.failed} failed): the expert fails too often; partial data kept in "
                    f"{partial}"
                )
            rec = expert(grab if grab is not None else env, seed + st.attempts)
            st.attempts += 1
            ep = as_episode(rec)
            ep.source = f"{env_name}:seed={ep.seed}"
            if hasattr(rec, "sim_unstable"):
                ep.extra["sim_unstable"] = bool(rec.sim_unstable)
            problems = episode_problems(ep, kept)
            if (not bool(rec.success) and not keep_failed) or problems:
                st.failed += 1  # a failed rollout, or one without exploration then skill (cannot be stored)
                for p in problems:
                    logger.warning("skipping a rollout: %s", p)
                continue
            frames = None
            if grab is not None:
                T = len(np.asarray(rec.states))
                frames = {IMAGE_KEY: np.stack(grab.frames[:T])}
            if writer is None:
                writer = open_writer(None if frames is None else frames[IMAGE_KEY][0])
            saving = True
            writer.add(ep, frames=frames)
            saving = False
            kept += 1
            since_checkpoint += 1
            if since_checkpoint >= checkpoint_every:
                checkpoint(writer)
                since_checkpoint = 0
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            if saving:  # interrupted inside LeRobot's save: back to the last checkpoint, loadable now
                writer.abort()
                restore_checkpoint(partial)
            else:
                checkpoint(writer)

    assert writer is not None
    info = {
        "created_by": "record",
        "env": env_name,
        "seed": seed,
        "attempts": st.attempts,
        "failed_expert_episodes": st.failed,
        "keep_failed": keep_failed,
        "repo_id": repo_id,
        "randomize": level,  # sim_envs.randomization level the demonstrations were recorded under
    }
    if root.exists():  # --overwrite
        shutil.rmtree(root)
    partial.rename(root)  # already complete and loadable: no rewrite
    EpisodeWriter(root).close(info)  # the final sidecars; no checkpoint record in a finished dataset
    return root

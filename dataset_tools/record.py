"""Roll out the sim experts into a dataset, resumably.

Episodes are saved into `<root>.partial/` (beside the target) and checkpointed after each one (LeRobot
finalize + sidecars + `meta/seq2seq_record.json`), so an interrupted recording leaves every saved episode
loadable by `LeRobotDataset(root=<root>.partial)` and `--resume` continues with the next seed. When all
episodes are in, they are rewritten into `<root>` in one go (one data file) and the partial folder goes.

Attempt k uses seed `seed + k`. Failed expert episodes are left out (their seeds are skipped, and counted
in the dataset sidecar) unless `keep_failed`, which keeps them with `success: false` in the episode sidecar.

The dataset gets an L = `context_frames` episode context (`observation.context`, None: none); a resumed
recording keeps the one its partial folder has. A kept rollout longer than L stops the recording with a
`RecordError` (dropping it would bias the dataset towards short episodes), before it is saved.
"""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools import schema
from dataset_tools.episode import as_episode, context_problems, episode_problems
from dataset_tools.reader import read_episodes
from dataset_tools.writer import EpisodeWriter, check_target, write_episodes

# name -> (gymnasium id, task string). An env is available when `import sim_envs` registers its id.
ENVS: dict[str, tuple[str, str]] = {
    "door_open": ("Seq2Seq/DoorOpen-v0", "open the door"),
    "snap_on": ("Seq2Seq/SnapOn-v0", "snap the part on"),
}
STATE_FILE = "meta/seq2seq_record.json"
IMAGE_KEY = "observation.images.front"
logger = logging.getLogger(__name__)


class RecordError(RuntimeError):
    pass


def available_envs() -> list[str]:
    try:
        import gymnasium

        import sim_envs  # noqa: F401  (registers the envs)
    except ImportError:
        return []
    return [name for name, (gym_id, _) in ENVS.items() if gym_id in gymnasium.registry]


def make_env(name: str, render: bool = False) -> Any:
    avail = available_envs()
    if name not in avail:
        listed = ", ".join(avail) if avail else "none (is sim_envs installed and importable?)"
        known = "" if name in ENVS else f" (known names: {', '.join(ENVS)})"
        raise RecordError(f"env {name!r} is not available{known}; available envs: {listed}")
    import gymnasium

    if render:
        return gymnasium.make(ENVS[name][0], render_mode="rgb_array")
    return gymnasium.make(ENVS[name][0])


def default_expert() -> Callable[..., Any]:
    import importlib

    fn: Callable[..., Any] = importlib.import_module("sim_envs.experts").run_expert_episode
    return fn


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
    env: str
    seed: int
    keep_failed: bool
    videos: bool
    attempts: int = 0
    failed: int = 0


def _write_state(partial: Path, st: RecordState) -> None:
    path = partial / STATE_FILE
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(asdict(st), indent=2))
    tmp.replace(path)


def partial_path(root: Path) -> Path:
    return root.parent / f"{root.name}.partial"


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
    context_frames: int | None = schema.CONTEXT_FRAMES,
) -> Path:
    """Record `episodes` kept expert episodes of `env_name` into `root`. `expert`/`env` override the sim."""
    root = Path(root).absolute()
    partial = partial_path(root)
    repo_id = repo_id or f"local/{root.name}"
    max_attempts = max_attempts if max_attempts is not None else 3 * episodes + 10
    if episodes < 1:
        raise RecordError(f"--episodes {episodes}, expected >= 1")
    if context_frames is not None and context_frames < 1:
        raise RecordError(f"--context-frames {context_frames}, expected >= 1 (or --no-context)")
    if resume:
        if not (partial / STATE_FILE).is_file():
            where = f"{root} is complete" if root.exists() else f"no interrupted recording at {partial}"
            raise RecordError(f"nothing to resume: {where}; run without --resume to start a recording")
        st = RecordState(**json.loads((partial / STATE_FILE).read_text()))
        mine = RecordState(env_name, seed, keep_failed, videos)
        for k in ("env", "seed", "keep_failed", "videos"):
            if getattr(st, k) != getattr(mine, k):
                raise RecordError(
                    f"--resume with {k}={getattr(mine, k)!r}, but the interrupted recording at "
                    f"{partial} used {k}={getattr(st, k)!r}: pass the same options"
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
        st = RecordState(env_name, seed, keep_failed, videos)

    task = ENVS.get(env_name, ("", schema.DEFAULT_TASK))[1]
    if env is None:
        env = make_env(env_name, render=videos)
    if expert is None:
        expert = default_expert()
    grab = FrameGrabber(env) if videos else None
    extra_features = None
    writer: EpisodeWriter | None = None

    def open_writer(first_frame: np.ndarray | None) -> EpisodeWriter:
        nonlocal extra_features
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
            context_frames=context_frames,
        )

    if partial.exists():
        writer = open_writer(None)
        if writer.context_frames != context_frames:
            logger.warning(
                "resuming %s with its context_frames=%s (asked for %s): one recording, one context",
                partial,
                writer.context_frames,
                context_frames,
            )
            context_frames = writer.context_frames
        done_seeds = [int(r["seed"]) for r in writer.rows if r.get("seed") is not None]
        if done_seeds:  # a kill between checkpoint and state write: never redo a saved seed
            st.attempts = max(st.attempts, max(done_seeds) - seed + 1)
    kept = writer.num_episodes if writer else 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, initial=min(kept, episodes), desc=f"record {env_name}", unit="ep")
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
                if partial.exists():
                    _write_state(partial, st)
                continue
            if context_problems([ep], context_frames):
                saved = (
                    f"the {kept} episode(s) saved so far are in {partial}" if kept else "nothing was saved"
                )
                raise RecordError(
                    f"{ep.source}: episode {kept}, field '{schema.CONTEXT}': {len(ep)} frames, more than the "
                    f"{context_frames} the episode context holds (expected at most {context_frames}). "
                    f"Recording stopped before saving it ({saved}); start over with --overwrite "
                    f"--context-frames {len(ep)} (or larger), or --no-context"
                )
            frames = None
            if grab is not None:
                T = len(np.asarray(rec.states))
                frames = {IMAGE_KEY: np.stack(grab.frames[:T])}
            if writer is None:
                writer = open_writer(None if frames is None else frames[IMAGE_KEY][0])
            writer.add(ep, frames=frames)
            writer.checkpoint({"created_by": "record (partial)", "env": env_name})
            _write_state(partial, st)
            kept += 1
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.checkpoint({"created_by": "record (partial)", "env": env_name})
            _write_state(partial, st)

    info = {
        "created_by": "record",
        "env": env_name,
        "seed": seed,
        "attempts": st.attempts,
        "failed_expert_episodes": st.failed,
        "keep_failed": keep_failed,
        "repo_id": repo_id,
    }
    assert writer is not None
    if videos:  # video files cannot go through the in-memory rewrite: move the checkpointed folder as is
        meta = json.loads((partial / schema.DATASET_SIDECAR).read_text())
        (partial / schema.DATASET_SIDECAR).write_text(json.dumps({**meta, **info}, indent=2))
        (partial / STATE_FILE).unlink()
        if root.exists():
            shutil.rmtree(root)
        partial.rename(root)
        return root
    eps = read_episodes(partial)
    write_episodes(
        root,
        eps,
        fps=schema.DEFAULT_FPS,
        task=task,
        repo_id=repo_id,
        overwrite=overwrite,
        with_hidden_state=True,
        dataset_info=info,
        context_frames=context_frames,
    )
    shutil.rmtree(partial)
    return root

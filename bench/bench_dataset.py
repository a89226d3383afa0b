"""Dataset tools benchmark: writing a dataset from in-memory arrays, and reading training samples back.

1. Frames/s of writing E episodes x T frames (no simulation), every dataset with the per-frame episode
   context `observation.context` (L = max(T, schema.CONTEXT_FRAMES) frames), with
   - `loop`: the plain LeRobot way, one `add_frame` per step then `save_episode()`;
   - `whole`: whole episodes through `save_episode(episode_data=...)`, LeRobot otherwise unchanged;
   - `fast`: `dataset_tools.writer.write_episodes` (whole episodes + skipping LeRobot/datasets work that
     is a no-op for low-dim features; atomic temp folder + rename; sidecars);
   - `fast_noctx`: the same without the context column (`context_frames=None`), its cost;
   all in the same run, on the same arrays; the written values are checked equal. The two LeRobot baselines
   are slow (LeRobot's histogram statistics of the 26 L context dimensions), so they run
   `--baseline-repeats` times, the `fast` ones `--repeats` times (best of).
2. Seq2seq training samples/s read back through LeRobot's dataloader (torch DataLoader, batch B):
   - `frames`: one frame per sample carrying its episode in `observation.context`, no delta window (what
     the policy trains on);
   - `windows`: the policy's whole-episode windows without the context (delta indices range(-(L-1), L) on
     observation.state, observation.phase and action, L = max episode length).
3. Disk size of the `fast` and `fast_noctx` datasets.

    HF_HUB_OFFLINE=1 python bench/bench_dataset.py [--episodes 100 --length 100 --batch-size 64]
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dataset_tools import schema
from dataset_tools.reader import load_frames
from dataset_tools.writer import episode_buffer, write_episodes


def make_episodes(E: int, T: int, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [
        {
            "states": rng.normal(size=(T, schema.STATE_DIM)).astype(np.float32),
            "actions": rng.normal(scale=0.01, size=(T, schema.ACTION_DIM)).astype(np.float32),
            "phases": (np.arange(T) >= T // 3).astype(np.float32),
            "hidden_state": rng.uniform(-0.05, 0.05, size=3).astype(np.float32),
            "seed": i,
        }
        for i in range(E)
    ]


def write_loop(root: Path, eps: list[dict], context_frames: int) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(
        "bench/loop",
        schema.DEFAULT_FPS,
        schema.features(True, context_frames),
        root=root,
        use_videos=False,
        video_backend="pyav",
    )
    for e in eps:
        ctx = schema.episode_context(e["states"], e["actions"], e["phases"], context_frames)  # (L * C,)
        for t in range(len(e["states"])):
            ds.add_frame(
                {
                    schema.OBS_STATE: e["states"][t],
                    schema.ACTION: e["actions"][t],
                    schema.PHASE: e["phases"][t : t + 1],
                    schema.HIDDEN_STATE: e["hidden_state"],
                    schema.CONTEXT: ctx,
                    "task": schema.DEFAULT_TASK,
                }
            )
        ds.save_episode()
    ds.finalize()


def write_whole(root: Path, eps: list[dict], context_frames: int) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from dataset_tools.episode import as_episode

    ds = LeRobotDataset.create(
        "bench/whole",
        schema.DEFAULT_FPS,
        schema.features(True, context_frames),
        root=root,
        use_videos=False,
        video_backend="pyav",
    )
    for i, e in enumerate(eps):
        buf = episode_buffer(as_episode(e), i, schema.DEFAULT_FPS, schema.DEFAULT_TASK, True, context_frames)
        ds.save_episode(episode_data=buf)
    ds.finalize()


def write_fast(root: Path, eps: list[dict], context_frames: int | None) -> None:
    write_episodes(root, eps, repo_id="bench/fast", context_frames=context_frames)


def folder_mb(root: Path) -> float:
    return sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) / 1e6


def bench_write(E: int, T: int, tmp: Path, repeats: int, baseline_repeats: int) -> dict[str, float]:
    eps = make_episodes(E, T)
    L = max(T, schema.CONTEXT_FRAMES)
    n = E * T
    write_loop(tmp / "warm_loop", make_episodes(2, 10), L)  # imports, caches: untimed
    write_fast(tmp / "warm_fast", make_episodes(2, 10), L)
    out: dict[str, float] = {}
    runs: tuple[tuple[str, Callable[[Path, list[dict]], None], int], ...] = (
        ("loop", lambda r, e: write_loop(r, e, L), baseline_repeats),
        ("whole", lambda r, e: write_whole(r, e, L), baseline_repeats),
        ("fast", lambda r, e: write_fast(r, e, L), repeats),
        ("fast_noctx", lambda r, e: write_fast(r, e, None), repeats),
    )
    for name, fn, reps in runs:
        best = float("inf")
        for k in range(reps):
            root = tmp / f"{name}{k}"
            t0 = time.perf_counter()
            fn(root, eps)
            best = min(best, time.perf_counter() - t0)
        out[name] = n / best
    ref = load_frames(tmp / "loop0")
    for name in ("whole", "fast", "fast_noctx"):
        got = load_frames(tmp / f"{name}0")
        for key in (
            schema.OBS_STATE,
            schema.ACTION,
            schema.PHASE,
            schema.CONTEXT,
            "timestamp",
            "frame_index",
            "episode_index",
        ):
            if key in got:  # fast_noctx has no context
                np.testing.assert_array_equal(
                    np.stack(got[key].to_numpy()), np.stack(ref[key].to_numpy()), err_msg=key
                )
    return out


def bench_read(
    root: Path, batch_size: int, workers: int, max_batches: int, windows: bool
) -> tuple[float, tuple[int, ...]]:
    """Samples/s and the shape of a sample's widest key: one frame with its context, or a window."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    meta = LeRobotDataset("bench/fast", root=root, video_backend="pyav")
    L = max(int(e["length"]) for e in meta.meta.episodes)
    dt = {
        k: [i / meta.fps for i in range(-(L - 1), L)] for k in (schema.OBS_STATE, schema.ACTION, schema.PHASE)
    }
    key = schema.ACTION if windows else schema.CONTEXT
    ds = LeRobotDataset(
        "bench/fast", root=root, delta_timestamps=dt if windows else None, video_backend="pyav"
    )
    loader = torch.utils.data.DataLoader(
        ds, batch_size=batch_size, shuffle=True, num_workers=workers, drop_last=True, persistent_workers=False
    )
    it = iter(loader)
    b = next(it)  # worker start-up and first batch not timed
    shape = tuple(b[key].shape[1:])
    n, t0 = 0, time.perf_counter()
    for _ in range(max_batches):
        try:
            b = next(it)
        except StopIteration:
            break
        assert tuple(b[key].shape) == (batch_size, *shape)
        n += batch_size
    return n / (time.perf_counter() - t0), shape


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--length", type=int, default=100, help="frames per episode")
    ap.add_argument("--repeats", type=int, default=2, help="best of N for the fast writes")
    ap.add_argument("--baseline-repeats", type=int, default=1, help="best of N for the LeRobot writes")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--batches", type=int, default=30, help="timed batches of windows (frames: 10x)")
    args = ap.parse_args()
    logging.getLogger("lerobot").setLevel(logging.ERROR)
    tmp = Path(tempfile.mkdtemp(prefix="bench_dataset_"))
    try:
        w = bench_write(args.episodes, args.length, tmp, args.repeats, args.baseline_repeats)
        print(
            f"write {args.episodes} episodes x {args.length} frames (frames/s, best of "
            f"{args.baseline_repeats} for loop/whole, {args.repeats} for fast):"
        )
        for k, v in w.items():
            ms = 1e3 * args.length / v
            print(f"  {k:<10} {v:>10.0f}   x{v / w['loop']:.1f} vs loop   {ms:7.1f} ms/episode")
        sizes = {k: folder_mb(tmp / f"{k}0") for k in ("fast", "fast_noctx")}
        print(f"disk: fast {sizes['fast']:.2f} MB, fast_noctx {sizes['fast_noctx']:.2f} MB")
        print("read seq2seq training samples through LeRobot's dataloader (samples/s):")
        for windows in (False, True):
            root = tmp / ("fast_noctx0" if windows else "fast0")
            for workers in (0, 2):
                batches = args.batches if windows else 10 * args.batches
                sps, shape = bench_read(root, args.batch_size, workers, batches, windows)
                what = f"windows, {schema.ACTION} {shape}" if windows else f"frames, {schema.CONTEXT} {shape}"
                print(f"  {what:<38} num_workers={workers}  batch {args.batch_size}  {sps:>8.0f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

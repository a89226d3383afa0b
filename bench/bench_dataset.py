"""Dataset tools benchmark: writing a dataset from in-memory arrays, and reading training windows back.

1. Frames/s of writing E episodes x T frames (no simulation) with
   - `loop`: the plain LeRobot way, one `add_frame` per step then `save_episode()`;
   - `whole`: whole episodes through `save_episode(episode_data=...)`, LeRobot otherwise unchanged;
   - `fast`: `dataset_tools.writer.write_episodes` (whole episodes + skipping LeRobot/datasets work that
     is a no-op for low-dim features; atomic temp folder + rename; sidecars).
   All three in the same run, on the same arrays; the written values are checked equal.
2. Seq2seq training samples/s read back through LeRobot's dataloader: LeRobotDataset with the policy's
   windows (delta indices range(-(L-1), L) on observation.state, observation.phase and action, L = max
   episode length) in a torch DataLoader.

    HF_HUB_OFFLINE=1 python bench/bench_dataset.py [--episodes 100 --length 150 --batch-size 64]
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
import tempfile
import time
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


def write_loop(root: Path, eps: list[dict]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(
        "bench/loop",
        schema.DEFAULT_FPS,
        schema.features(True),
        root=root,
        use_videos=False,
        video_backend="pyav",
    )
    for e in eps:
        for t in range(len(e["states"])):
            ds.add_frame(
                {
                    schema.OBS_STATE: e["states"][t],
                    schema.ACTION: e["actions"][t],
                    schema.PHASE: e["phases"][t : t + 1],
                    schema.HIDDEN_STATE: e["hidden_state"],
                    "task": schema.DEFAULT_TASK,
                }
            )
        ds.save_episode()
    ds.finalize()


def write_whole(root: Path, eps: list[dict]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from dataset_tools.episode import as_episode

    ds = LeRobotDataset.create(
        "bench/whole",
        schema.DEFAULT_FPS,
        schema.features(True),
        root=root,
        use_videos=False,
        video_backend="pyav",
    )
    for i, e in enumerate(eps):
        ds.save_episode(
            episode_data=episode_buffer(as_episode(e), i, schema.DEFAULT_FPS, schema.DEFAULT_TASK, True)
        )
    ds.finalize()


def bench_write(E: int, T: int, tmp: Path, repeats: int) -> dict[str, float]:
    eps = make_episodes(E, T)
    n = E * T
    for name, fn in (("warm_loop", write_loop), ("warm_fast", write_episodes)):  # imports, caches: untimed
        fn(tmp / name, make_episodes(2, 10))
    out: dict[str, float] = {}
    for name, fn in (
        ("loop", write_loop),
        ("whole", write_whole),
        ("fast", lambda r, e: write_episodes(r, e, repo_id="bench/fast")),
    ):
        best = float("inf")
        for k in range(repeats):
            root = tmp / f"{name}{k}"
            t0 = time.perf_counter()
            fn(root, eps)
            best = min(best, time.perf_counter() - t0)
        out[name] = n / best
    ref = load_frames(tmp / "loop0")
    for name in ("whole", "fast"):
        got = load_frames(tmp / f"{name}0")
        for key in (
            schema.OBS_STATE,
            schema.ACTION,
            schema.PHASE,
            "timestamp",
            "frame_index",
            "episode_index",
        ):
            np.testing.assert_array_equal(
                np.stack(got[key].to_numpy()), np.stack(ref[key].to_numpy()), err_msg=key
            )
    return out


def bench_read(root: Path, batch_size: int, workers: int, max_batches: int) -> tuple[float, int]:
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    meta = LeRobotDataset("bench/fast", root=root, video_backend="pyav")
    L = max(int(e["length"]) for e in meta.meta.episodes)
    dt = {
        k: [i / meta.fps for i in range(-(L - 1), L)] for k in (schema.OBS_STATE, schema.ACTION, schema.PHASE)
    }
    ds = LeRobotDataset("bench/fast", root=root, delta_timestamps=dt, video_backend="pyav")
    loader = torch.utils.data.DataLoader(
        ds, batch_size=batch_size, shuffle=True, num_workers=workers, drop_last=True, persistent_workers=False
    )
    it = iter(loader)
    next(it)  # worker start-up and first batch not timed
    n, t0 = 0, time.perf_counter()
    for _ in range(max_batches):
        try:
            b = next(it)
        except StopIteration:
            break
        assert b[schema.ACTION].shape == (batch_size, 2 * L - 1, schema.ACTION_DIM)
        n += batch_size
    return n / (time.perf_counter() - t0), L


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--length", type=int, default=150, help="frames per episode")
    ap.add_argument("--repeats", type=int, default=2, help="best of N for writing")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--batches", type=int, default=30)
    args = ap.parse_args()
    logging.getLogger("lerobot").setLevel(logging.ERROR)
    tmp = Path(tempfile.mkdtemp(prefix="bench_dataset_"))
    try:
        w = bench_write(args.episodes, args.length, tmp, args.repeats)
        print(f"write {args.episodes} episodes x {args.length} frames (frames/s, best of {args.repeats}):")
        for k, v in w.items():
            print(f"  {k:<6} {v:>10.0f}   x{v / w['loop']:.1f} vs loop")
        print("read seq2seq training windows through LeRobot's dataloader (samples/s):")
        for workers in (0, 2):
            sps, L = bench_read(tmp / "fast0", args.batch_size, workers, args.batches)
            print(f"  num_workers={workers}  batch {args.batch_size}  window 2L-1={2 * L - 1}  {sps:>8.0f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

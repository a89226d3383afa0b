"""The main job (`make demo`): record expert demonstrations, train Seq2Seq with lerobot-train, evaluate.

On the embedded default, the simulated door-open task, with no hardware and no network:

1. record `--episodes` (50) expert demonstrations (exploration + oracle skill) into a LeRobot dataset;
2. train Seq2Seq through `lerobot-train --config_path=configs/door_open_seq2seq.json` (unchanged LeRobot);
3. evaluate the checkpoint on `--eval-episodes` (200) held-out seeded episodes: success with a 95% Wilson
   interval, contact forces, per-episode rows;
4. save a rerun recording of one evaluated episode (`seq2seq-replay`).

Every stage shows its progress; the artefacts' paths are printed at the end.
Usage: python -m lerobot_seq2seq.scripts.demo [--episodes 50] [--steps 1500] [--eval-episodes 200]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO / "configs" / "door_open_seq2seq.json"


def _stage(n: int, text: str) -> None:
    print(f"\n[{n}/4] {text}", flush=True)


def _lerobot_train() -> str:
    found = shutil.which("lerobot-train") or str(Path(sys.executable).parent / "lerobot-train")
    if not Path(found).exists():
        raise FileNotFoundError("lerobot-train not found: install the project first (`make setup`).")
    return found


def train(config: Path, dataset_root: Path, output_dir: Path, steps: int, batch_size: int | None) -> Path:
    """Run lerobot-train as a user would; returns the last checkpoint's pretrained_model folder."""
    cmd = [
        _lerobot_train(),
        f"--config_path={config}",
        f"--dataset.repo_id=local/{dataset_root.name}",
        f"--dataset.root={dataset_root}",
        f"--output_dir={output_dir}",
        f"--steps={steps}",
        f"--save_freq={steps}",
        f"--log_freq={max(1, min(100, steps // 10))}",
        f"--policy.scheduler_decay_steps={steps}",
        f"--policy.scheduler_warmup_steps={max(1, steps // 15)}",
    ]
    if batch_size is not None:
        cmd.append(f"--batch_size={batch_size}")
    # One torch thread: the data worker needs the other core (2 threads + a worker oversubscribe 2 cores
    # and run ~4x slower here).
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1"), "OMP_NUM_THREADS": "1"}
    log = output_dir.parent / "train.log"
    print(f"    {' '.join(cmd)}\n    (full log: {log})", flush=True)
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, text=True)
        _follow(log, proc)
    if proc.returncode != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"lerobot-train failed (exit {proc.returncode}); end of {log}:\n{tail}")
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def _follow(log: Path, proc: subprocess.Popen) -> None:
    """Show lerobot-train's progress bar and loss lines while it runs."""
    seen = 0
    while True:
        done = proc.poll() is not None
        text = log.read_text(errors="replace")
        new, seen = text[seen:], len(text)
        for chunk in new.replace("\r", "\n").splitlines():
            if "ot_train.py" in chunk and "step:" in chunk:
                print("    " + chunk.split("ot_train.py")[-1].split(" ", 1)[-1][:150], flush=True)
        if done:
            return
        time.sleep(2.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=50, help="expert demonstrations to record")
    ap.add_argument("--steps", type=int, default=1500, help="lerobot-train steps")
    ap.add_argument("--batch-size", type=int, default=None, help="override the config's batch size")
    ap.add_argument("--eval-episodes", type=int, default=200)
    ap.add_argument("--n-envs", type=int, default=4, help="vector envs during evaluation")
    ap.add_argument("--seed", type=int, default=0, help="recording seed (evaluation seeds are disjoint)")
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="lerobot-train config JSON")
    ap.add_argument("--output-dir", type=Path, default=Path("outputs/demo"))
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier demo's outputs")
    ap.add_argument("--no-replay", action="store_true", help="skip the rerun recording")
    args = ap.parse_args(argv)

    from dataset_tools.record import record
    from lerobot_seq2seq.scripts.eval import EvalConfig, evaluate

    out = args.output_dir.absolute()
    if out.exists():
        if not args.overwrite:
            print(f"error: {out} exists; pass --overwrite to replace it or --output-dir to choose another")
            return 1
        shutil.rmtree(out)
    out.mkdir(parents=True)
    data, train_dir, eval_dir = out / "data" / "door_open", out / "train", out / "eval"
    t0 = time.perf_counter()

    _stage(1, f"recording {args.episodes} expert demonstrations on the simulated door -> {data}")
    record("door_open", args.episodes, data, seed=args.seed)
    t_record = time.perf_counter() - t0

    _stage(2, f"training Seq2Seq with lerobot-train for {args.steps} steps -> {train_dir}")
    t1 = time.perf_counter()
    ckpt = train(args.config, data, train_dir, args.steps, args.batch_size)
    t_train = time.perf_counter() - t1

    _stage(3, f"evaluating on {args.eval_episodes} held-out episodes -> {eval_dir}")
    t2 = time.perf_counter()
    result = evaluate(
        EvalConfig(
            policy_path=str(ckpt), episodes=args.eval_episodes, n_envs=args.n_envs, output_dir=str(eval_dir)
        )
    )
    t_eval = time.perf_counter() - t2
    summary = result["summary"]

    rrd = out / "episode.rrd"
    if args.no_replay:
        _stage(4, "rerun recording skipped (--no-replay)")
    else:
        _stage(4, f"saving a rerun recording of evaluation episode 0 -> {rrd}")
        from lerobot_seq2seq.scripts.replay import main as replay_main

        first_seed = result["episodes"][0]["seed"]
        rc = replay_main(["--policy.path", str(ckpt), "--env", "door_open", "--seed", str(first_seed),
                          "--save", str(rrd)])  # fmt: skip
        if rc != 0:
            print(f"    (replay failed with exit {rc}; the rest of the demo is unaffected)")

    timings = {
        "record_s": t_record,
        "train_s": t_train,
        "eval_s": t_eval,
        "total_s": time.perf_counter() - t0,
    }
    (out / "demo_summary.json").write_text(json.dumps({"summary": summary, "timings": timings}, indent=2))
    print("\n" + "=" * 78)
    print(f"Seq2Seq on door-open, {args.episodes} demos, {args.steps} steps: {summary['summary']}")
    print(f"mean peak contact force {summary['mean_peak_contact_force']:.1f} N")
    print(f"time: record {t_record:.0f} s, train {t_train:.0f} s, evaluate {t_eval:.0f} s")
    print(f"dataset    {data}")
    print(f"checkpoint {ckpt}")
    print(f"results    {eval_dir / 'eval_info.json'}  and  {eval_dir / 'eval_table.md'}")
    if not args.no_replay and rrd.exists():
        print(f"replay     {rrd}   (open with: rerun {rrd})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The main job (`make demo`, `seq2seq-demo`): record expert demonstrations, train Seq2Seq and Seq2Seq-Oracle
with lerobot-train, evaluate, and replay one episode with the online estimate of the hidden pose.

On a simulated task of the registry (default: door-open; `--env snap_on` for the DIN-rail snap-on), with no
hardware and no network:

1. record `--episodes` (50) expert demonstrations (exploration + oracle skill) into a LeRobot dataset;
2. train Seq2Seq through `lerobot-train --config_path=configs/<task>_seq2seq.json` (unchanged LeRobot);
3. train Seq2Seq-Oracle (`configs/<task>_seq2seq_oracle.json`, Eq. 7: its belief is trained towards the
   hidden pose, so it can be read as an estimate of it; `--no-oracle` skips it);
4. evaluate the checkpoints on `--eval-episodes` (200) held-out seeded episodes: success with a 95% Wilson
   interval, contact forces, the task's metrics, per-episode rows;
5. save a rerun recording of one held-out episode rolled out live with the Oracle (`seq2seq-replay`): the
   wrench, the plan against the execution, and the online estimate error against the true pose after every
   exploration step (the paper's Fig. 8b for one episode). Without the Oracle, the plain Seq2Seq is replayed
   (its latent is an arbitrary code: no error is shown).

Every stage shows its progress; the artefacts' paths are printed at the end.
Usage: seq2seq-demo [--env door_open] [--episodes 50] [--steps 1500] [--eval-episodes 200] [--no-oracle]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from dataset_tools.record import record
from lerobot_seq2seq.harness.checkpoints import load_checkpoint
from lerobot_seq2seq.harness.evaluation import EvalConfig, evaluate
from lerobot_seq2seq.harness.tasks import TaskError, task_spec
from lerobot_seq2seq.harness.training import config_for, train
from lerobot_seq2seq.viz.rerun_log import Output, send
from lerobot_seq2seq.viz.trace import trace_from_rollout


def _stage(n: int, total: int, text: str) -> None:
    print(f"\n[{n}/{total}] {text}", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="door_open", help="simulated task of the registry (door_open, snap_on)")
    ap.add_argument("--episodes", type=int, default=50, help="expert demonstrations to record")
    ap.add_argument("--steps", type=int, default=1500, help="lerobot-train steps (each policy)")
    ap.add_argument("--batch-size", type=int, default=None, help="override the configs' batch size")
    ap.add_argument("--eval-episodes", type=int, default=200)
    ap.add_argument("--n-envs", type=int, default=4, help="vector envs during evaluation")
    ap.add_argument("--seed", type=int, default=0, help="recording seed (evaluation seeds are disjoint)")
    ap.add_argument(
        "--config", type=Path, default=None, help="Seq2Seq config (default configs/<env>_seq2seq.json)"
    )
    ap.add_argument("--no-oracle", action="store_true", help="do not train Seq2Seq-Oracle (replay Seq2Seq)")
    ap.add_argument(
        "--output-dir", type=Path, default=None, help="default outputs/demo (door) or outputs/demo_<env>"
    )
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier demo's outputs")
    ap.add_argument("--no-replay", action="store_true", help="skip the rerun recording")
    args = ap.parse_args(argv)

    problems = []
    try:
        spec = task_spec(args.env)
    except TaskError as exc:
        problems.append(str(exc))
    for flag, value in (("--episodes", args.episodes), ("--steps", args.steps),
                        ("--eval-episodes", args.eval_episodes), ("--n-envs", args.n_envs),
                        ("--batch-size", args.batch_size)):  # fmt: skip
        if value is not None and value < 1:
            problems.append(f"{flag} {value}, expected >= 1")
    if args.seed < 0:
        problems.append(f"--seed {args.seed}, expected >= 0")
    if problems:  # every problem at once, before anything is written
        print("seq2seq-demo: error: " + "; ".join(problems), file=sys.stderr)
        return 1
    try:
        configs = {"Seq2Seq": args.config or config_for(spec.name)}
        if not args.no_oracle:
            configs["Seq2Seq-Oracle"] = config_for(spec.name, "seq2seq_oracle")
    except FileNotFoundError as exc:
        print(f"seq2seq-demo: error: {exc}", file=sys.stderr)
        return 1
    default_out = Path("outputs/demo") if spec.name == "door_open" else Path(f"outputs/demo_{spec.name}")
    out = (args.output_dir or default_out).absolute()
    if out.exists():
        if not args.overwrite:
            print(
                f"seq2seq-demo: error: {out} exists; pass --overwrite to replace it or --output-dir to "
                "choose another",
                file=sys.stderr,
            )
            return 1
        shutil.rmtree(out)
    out.mkdir(parents=True)
    data = out / "data" / spec.name
    n_stages = 2 + 2 * len(configs) + 1
    t0 = time.perf_counter()
    timings: dict[str, float] = {}

    _stage(1, n_stages, f"recording {args.episodes} expert demonstrations on {spec.name} -> {data}")
    record(spec.name, args.episodes, data, seed=args.seed)
    timings["record_s"] = time.perf_counter() - t0

    stage = 2
    ckpts: dict[str, Path] = {}
    for name, config in configs.items():
        train_dir = out / ("train" if name == "Seq2Seq" else "train_oracle")
        _stage(stage, n_stages, f"training {name} with lerobot-train for {args.steps} steps -> {train_dir}")
        t1 = time.perf_counter()
        ckpts[name] = train(config, data, train_dir, args.steps, args.batch_size)
        timings[f"train_{'oracle_' if name != 'Seq2Seq' else ''}s"] = time.perf_counter() - t1
        stage += 1

    results: dict[str, Any] = {}
    for name, ckpt in ckpts.items():
        eval_dir = out / ("eval" if name == "Seq2Seq" else "eval_oracle")
        _stage(stage, n_stages, f"evaluating {name} on {args.eval_episodes} held-out episodes -> {eval_dir}")
        t2 = time.perf_counter()
        results[name] = evaluate(
            EvalConfig(
                policy_path=str(ckpt),
                env=spec.name,
                episodes=args.eval_episodes,
                n_envs=args.n_envs,
                output_dir=str(eval_dir),
            )
        )
        timings[f"eval_{'oracle_' if name != 'Seq2Seq' else ''}s"] = time.perf_counter() - t2
        stage += 1

    rrd = out / "episode.rrd"
    replayed = "Seq2Seq-Oracle" if "Seq2Seq-Oracle" in ckpts else "Seq2Seq"
    latent = ""
    if args.no_replay:
        _stage(stage, n_stages, "rerun recording skipped (--no-replay)")
    else:
        _stage(stage, n_stages, f"saving a rerun recording of held-out episode 0 ({replayed}) -> {rrd}")
        first_seed = int(results[replayed]["episodes"][0]["seed"])
        try:
            trace = trace_from_rollout(load_checkpoint(ckpts[replayed]), spec.name, first_seed)
            send(trace, Output(save=str(rrd)))
            latent = trace.latent_status
            print(f"    {latent}")
        except (ImportError, ValueError, FileNotFoundError) as exc:
            print(f"    (replay failed: {exc}; the rest of the demo is unaffected)")
    timings["total_s"] = time.perf_counter() - t0

    summary = results["Seq2Seq"]["summary"]
    (out / "demo_summary.json").write_text(
        json.dumps(
            {
                "env": spec.name,
                "summary": summary,
                "summaries": {k: v["summary"] for k, v in results.items()},
                "replay": {"policy": replayed, "latent_status": latent},
                "timings": timings,
            },
            indent=2,
        )
    )
    print("\n" + "=" * 78)
    for name, res in results.items():
        s = res["summary"]
        print(f"{name} on {spec.name}, {args.episodes} demos, {args.steps} steps: {s['summary']}")
    print(f"mean peak contact force {summary['mean_peak_contact_force']:.1f} N (Seq2Seq)")
    print(
        "time: "
        + ", ".join(f"{k.removesuffix('_s').replace('_', ' ')} {v:.0f} s" for k, v in timings.items())
    )
    print(f"dataset    {data}")
    for name, ckpt in ckpts.items():
        print(f"checkpoint {ckpt}  ({name})")
    print(f"results    {out / 'eval' / 'eval_info.json'}  and  eval_table.md beside it")
    if not args.no_replay and rrd.exists():
        print(f"replay     {rrd}   (open with: rerun {rrd})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

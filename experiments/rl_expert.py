"""Imitating the RL expert (issue: RL baselines): does the gap to the paper's Seq2Seq / Oracle figures come
from the expert? The paper's skill expert was an RL agent (SAC with the target pose); ours is a script. This
records the demonstrations with a trained SAC-MDP agent as the skill expert (the task's scripted exploration
first, as the agent was trained after it), trains Seq2Seq and Seq2Seq-Oracle on them exactly as Table I
trains them on the scripted expert's (same recording seeds, so the same hidden poses and explorations; same
config, steps, training seeds and held-out episodes), and puts the two side by side.

    python experiments/rl_expert.py --env snap_on --checkpoint outputs/rl/snap_on_sac_mdp/checkpoint \
        --scripted outputs/exp/snap_on --out outputs/exp/snap_on_rl_expert

`--scripted` is the folder of experiments/table.py's run on the scripted expert's demonstrations (its
evaluations are read, not redone). Writes `rl_expert.md`, `rl_expert.json` and `rl_expert.png` into `--out`,
with the skill length of each dataset (control steps, mean and spread) beside the success rates. Resumable:
finished steps are skipped.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import sim_envs
from dataset_tools.schema import read_episode_sidecar
from lerobot_seq2seq.baselines.cli import record_with_agent
from lerobot_seq2seq.variants import VARIANTS

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (
    SeedSummary,
    add_training_arguments,
    evaluated,
    log,
    rate_of,
    seed_results,
    train_and_evaluate,
)

# the variants Table I's scripted rows were measured with (the absolute wrench: the defaults before 0.2.0),
# so that both sides of the comparison are read from runs trained alike
ROWS = ("Seq2Seq (absolute wrench)", "Seq2Seq-Oracle (absolute wrench)")


def agent_dataset(checkpoint: Path, episodes: int, out: Path, task: str) -> Path:
    """The demonstrations with the agent as the skill expert (recorded once; a partial one is redone)."""
    root = out / "data" / f"{task}_rl_expert_n{episodes}"
    if (root / "meta" / "info.json").is_file() and not (root.parent / f"{root.name}.partial").exists():
        return root
    log(f"recording {episodes} demonstrations of {task} with {checkpoint} as the skill expert -> {root}")
    return record_with_agent(checkpoint, episodes, root, overwrite=True)


def episode_facts(root: Path) -> tuple[list[int], list[int]]:
    """Each episode's recording seed and skill length in control steps (the dataset's per-episode
    sidecar, read once)."""
    rows = read_episode_sidecar(root)
    return [int(r["seed"]) for r in rows], [int(r["n_skill"]) for r in rows]


def seeds_of(out: Path, variant: Any, n_seeds: int) -> SeedSummary | None:
    """A variant's success over the training seeds from evaluations on disk (None if any is missing)."""
    results = seed_results(out, variant, n_seeds)
    return None if results is None else SeedSummary([rate_of(r) for r in results])


def run(args: argparse.Namespace) -> dict[str, Any]:
    spec = sim_envs.get_task(args.env)
    out, scripted = Path(args.out), Path(args.scripted)
    scripted_data = scripted / "data" / f"{spec.name}_n{args.episodes}"
    if not (scripted_data / "meta" / "info.json").is_file():
        raise SystemExit(
            f"--scripted {scripted}: expected the scripted expert's dataset at {scripted_data} (run "
            f"experiments/table.py --env {spec.name} --episodes {args.episodes} --out {scripted} first)"
        )
    t0 = time.perf_counter()
    data = agent_dataset(Path(args.checkpoint), args.episodes, out, spec.name)
    (rl_seeds, rl_steps), (scripted_seeds, scripted_steps) = episode_facts(data), episode_facts(scripted_data)
    same_poses = rl_seeds == scripted_seeds
    if not same_poses:  # the agent failed some poses (record skips failed episodes and draws further seeds)
        log(f"{data} and {scripted_data} hold different recording seeds: not exactly the same hidden poses")
    agent = evaluated(args.checkpoint, spec.name, out / "evals" / "rl_skill_expert", args.eval_episodes)
    expert = evaluated("expert", spec.name, scripted / "evals" / "expert", args.eval_episodes)
    result: dict[str, Any] = {
        "env": spec.name,
        "args": {k: str(v) for k, v in vars(args).items()},
        "experts": {"scripted": rate_of(expert), "rl": rate_of(agent)},
        "same_poses": same_poses,
        "skill_steps": {"scripted": scripted_steps, "rl": rl_steps},
        "rows": {},
    }
    for name in ROWS:
        variant = VARIANTS[name]
        train_and_evaluate(spec.name, variant, data, out, args.steps, args.eval_episodes, args.seeds)
        result["rows"][name] = {
            "rl": seeds_of(out, variant, args.seeds),
            "scripted": seeds_of(scripted, variant, args.seeds),
        }
    write(out, result, time.perf_counter() - t0)
    return result


def _spread(xs: list[int]) -> str:
    return f"{statistics.fmean(xs):.1f} ± {statistics.stdev(xs):.1f}" if len(xs) > 1 else "-"


def write(out: Path, result: dict[str, Any], wall: float) -> None:
    a = result["args"]
    ex, steps = result["experts"], result["skill_steps"]
    lines = [
        f"# Imitating the RL expert on {result['env']}: {a['episodes']} demonstrations (recording seeds "
        f"0..{int(a['episodes']) - 1}), {a['steps']} training steps, {a['eval_episodes']} held-out episodes",
        "",
        "| skill expert of the demonstrations | expert's own success | skill steps per demo | "
        + " | ".join(f"{n}: mean ± std (each seed)" for n in ROWS)
        + " |",
        "|---|---|---|" + "---|" * len(ROWS),
    ]
    for key, label in (("scripted", "scripted (the task's Expert)"), ("rl", f"RL agent ({a['checkpoint']})")):
        cells = []
        for name in ROWS:
            s = result["rows"][name][key]
            cells.append(s.markdown() if s is not None else "not evaluated")
        lines.append(f"| {label} | {ex[key]} | {_spread(steps[key])} | " + " | ".join(cells) + " |")
    same = "the same" if result["same_poses"] else "NOT the same (the agent failed some; others drawn)"
    lines += ["", f"Hidden poses of the two datasets: {same} recording seeds."]
    lines += ["", f"Wall time of this run (skipped steps excluded): {wall / 60:.1f} min."]
    (out / "rl_expert.md").write_text("\n".join(lines) + "\n")
    payload = {
        **{k: v for k, v in result.items() if k not in ("experts", "rows")},
        "experts": {k: {"successes": r.successes, "n": r.n, "ci95": [r.low, r.high]} for k, r in ex.items()},
        "rows": {
            name: {k: (s.to_json() if s is not None else None) for k, s in row.items()}
            for name, row in result["rows"].items()
        },
    }
    (out / "rl_expert.json").write_text(json.dumps(payload, indent=2))
    plot(out / "rl_expert.png", result)
    print("\n".join(lines))


def plot(path: Path, result: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    width = 0.38
    for j, (key, label, color) in enumerate(
        (("scripted", "scripted expert's demos", "tab:blue"), ("rl", "RL expert's demos", "tab:orange"))
    ):
        for i, name in enumerate(ROWS):
            s = result["rows"][name][key]
            if s is None:
                continue
            x = i + (j - 0.5) * width
            ax.bar(x, 100 * s.mean, width, color=color, alpha=0.75, label=label if i == 0 else None)
            pts = [100 * r.rate for r in s.rates]
            ax.scatter(np.full(len(pts), x), pts, c="k", s=12, zorder=3)
    ax.set_xticks(range(len(ROWS)), list(ROWS))
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"{result['env']}: imitating the scripted vs the RL expert\n(bars: mean over training "
                 "seeds; dots: each seed)", fontsize=9)  # fmt: skip
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="snap_on")
    ap.add_argument("--checkpoint", required=True, help="a SAC-MDP checkpoint trained after the exploration")
    ap.add_argument("--scripted", required=True, help="experiments/table.py's --out on the scripted demos")
    ap.add_argument("--episodes", type=int, default=50)
    add_training_arguments(ap)
    ap.add_argument("--out", required=True)
    run(ap.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())

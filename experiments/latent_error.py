"""The paper's Fig. 8b over many episodes: error of the online hidden-state estimate per exploration step.

Runs Oracle-trained Seq2Seq checkpoints (oracle_weight > 0, so z_t estimates the standardised hidden state) on
N held-out episodes of a task, un-standardises z_t with each checkpoint's preprocessor statistics and reports
the mean absolute error in x, y (mm) and yaw (deg) after each exploration step, next to the error of always
guessing the training mean (the "blind" estimate). Several labelled policies can be compared (e.g. z_T-only
against every-z_t supervision, or one curve per number of demonstrations); a policy given as a folder of runs
`seed*/checkpoints/last/pretrained_model` is averaged over its training seeds (the spread is drawn as a band).

    python experiments/latent_error.py --env snap_on \
        --policy "z_T only=outputs/exp/snap_on/runs/seq2seq_oracle" \
        --policy "every z_t=outputs/exp/snap_on/runs/oracle_all" --episodes 50 \
        --plot docs/latent_error_snap_on.png --csv docs/latent_error_snap_on.csv
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch

import lerobot_policy_seq2seq  # noqa: F401  registers the policy types and the envs
import sim_envs
from dataset_tools import schema
from lerobot_seq2seq.harness.checkpoints import LeRobotPolicy
from lerobot_seq2seq.harness.rollout import eval_seeds

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import checkpoints


def online_errors(ckpt: Path, env_name: str, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, T, 3) |estimate - truth| after each exploration step, and (3,) the blind error (training mean)."""
    lp = LeRobotPolicy(ckpt, env_name, "cpu")
    policy = lp.policy
    if float(getattr(policy.config, "oracle_weight", 0.0)) <= 0:
        raise SystemExit(f"{ckpt} was trained without the oracle term: its z is not a pose estimate")
    norm = next(s for s in lp.pre.steps if hasattr(s, "_tensor_stats"))
    stats = norm._tensor_stats[schema.HIDDEN_STATE]
    mean, std = stats["mean"].numpy(), stats["std"].numpy()
    env = sim_envs.get_task(env_name).make_env()
    errors, truths = [], []
    for s in eval_seeds(seed, episodes):
        obs, info = env.reset(seed=s)
        truth = np.asarray(info["hidden_state"], dtype=np.float64)
        lp.reset([s], obs[None], [info])
        for _ in range(policy.config.max_exploration_steps):  # the exploration part only
            action = lp.act(obs[None], [info])[0]
            obs, _, term, trunc, info = env.step(action)
            if term or trunc:
                break
        with torch.no_grad():  # (T, 3) standardised, one per exploration step (a wide belief: its head's)
            z = policy.model.estimate(torch.stack(policy.online_latents)[:, 0]).numpy()
        estimate = z * std + mean  # (T, 3) x m, y m, yaw rad
        err = np.abs(estimate - truth)
        err[:, 2] = np.abs((estimate[:, 2] - truth[2] + np.pi) % (2 * np.pi) - np.pi)
        errors.append(err)
        truths.append(truth)
    env.close()
    T = min(len(e) for e in errors)
    return np.stack([e[:T] for e in errors]), np.abs(np.stack(truths) - mean).mean(0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="door_open")
    ap.add_argument("--policy", action="append", required=True, help="LABEL=PATH or PATH (repeatable)")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plot", default=None)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    curves: dict[str, list[np.ndarray]] = {}
    blind = np.zeros(3)
    for item in args.policy:
        label, _, path = item.rpartition("=")
        label = label or Path(path).name
        for ckpt in checkpoints(Path(path)).values():
            err, blind = online_errors(ckpt, args.env, args.episodes, args.seed)
            curves.setdefault(label, []).append(err.mean(0))  # (T, 3) mean over episodes
    scales, units = np.array([1e3, 1e3, 180 / np.pi]), ("x (mm)", "y (mm)", "yaw (deg)")
    rows = []
    print(f"{args.env}: mean absolute error of the online estimate after exploration step t "
          f"({args.episodes} held-out episodes; mean over training seeds)")  # fmt: skip
    for label, per_seed in curves.items():
        T = min(len(c) for c in per_seed)
        stack = np.stack([c[:T] for c in per_seed]) * scales  # (S, T, 3)
        m, sd = stack.mean(0), stack.std(0)
        print(f"\n{label} ({len(per_seed)} seed(s))\n  t " + " ".join(f"{u:>10s}" for u in units))
        for t in range(T):
            print(f"{t + 1:3d} " + " ".join(f"{m[t, i]:10.2f}" for i in range(3)))
            rows.append([label, t + 1, *m[t].round(4), *sd[t].round(4), len(per_seed)])
    b = blind * scales
    print("\nblind (training mean): " + ", ".join(f"{u} {v:.2f}" for u, v in zip(units, b, strict=True)))
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(
                ["policy", "step", "x_mm", "y_mm", "yaw_deg", "x_mm_std", "y_mm_std", "yaw_deg_std", "seeds"]
            )
            w.writerows(rows)
            w.writerow(["blind (training mean)", "", *b.round(4), "", "", "", ""])
        print(f"wrote {args.csv}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
        for label, per_seed in curves.items():
            T = min(len(c) for c in per_seed)
            stack = np.stack([c[:T] for c in per_seed]) * scales
            steps = np.arange(1, T + 1)
            for i, ax in enumerate(axes):
                (line,) = ax.plot(steps, stack[:, :, i].mean(0), label=label)
                if len(per_seed) > 1:
                    ax.fill_between(steps, stack[:, :, i].min(0), stack[:, :, i].max(0), alpha=0.2,
                                    color=line.get_color())  # fmt: skip
        for i, ax in enumerate(axes):
            ax.axhline(b[i], ls="--", c="gray", label="training mean" if i == 0 else None)
            ax.set_xlabel("exploration step")
            ax.set_title(f"|error| {units[i]}")
            ax.set_ylim(bottom=0)
        axes[0].legend(fontsize=8)
        fig.suptitle(
            f"{args.env}: online estimate of the hidden pose (Oracle), {args.episodes} held-out episodes"
        )
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

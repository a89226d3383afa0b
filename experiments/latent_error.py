"""The paper's Fig. 8b over many episodes: error of the online hidden-state estimate per exploration step.

Runs an Oracle-trained Seq2Seq checkpoint (oracle_weight > 0, so z_t estimates the standardised hidden
state) on N held-out door episodes, un-standardises z_t with the checkpoint's preprocessor statistics and
prints the mean absolute error in x, y (mm) and yaw (deg) after each exploration step, next to the error of
always guessing the training mean (the "blind" estimate). Writes a plot with --plot.

Usage: python experiments/latent_error.py --policy.path CKPT [--episodes 50] [--plot latent_error.png]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch

import lerobot_policy_seq2seq  # noqa: F401  registers the policy types and the env
from dataset_tools import schema
from lerobot_seq2seq.scripts.eval import LeRobotPolicy, eval_seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy.path", dest="policy_path", required=True)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    lp = LeRobotPolicy(args.policy_path, "door_open", "cpu")
    policy = lp.policy
    if policy.config.oracle_weight <= 0:
        raise SystemExit("the checkpoint was trained without the oracle term: its z is not a pose estimate")
    norm = next(s for s in lp.pre.steps if hasattr(s, "_tensor_stats"))
    stats = norm._tensor_stats[schema.HIDDEN_STATE]
    mean, std = stats["mean"].numpy(), stats["std"].numpy()
    env = gym.make("Seq2Seq/DoorOpen-v0")
    errors, truths = [], []
    for seed in eval_seeds(args.seed, args.episodes):
        obs, info = env.reset(seed=seed)
        truth = np.asarray(info["hidden_state"], dtype=np.float64)
        lp.reset([seed], obs[None], [info])
        for _ in range(policy.config.max_exploration_steps):  # the exploration part only
            action = lp.act(obs[None], [info])[0]
            obs, _, term, trunc, info = env.step(action)
            if term or trunc:
                break
        z = torch.stack(policy.online_latents)[:, 0].numpy()  # (T, 3) standardised
        estimate = z * std + mean  # (T, 3) x m, y m, yaw rad
        errors.append(np.abs(estimate - truth))
        truths.append(truth)
    err = np.stack(errors)  # (N, T, 3)
    blind = np.abs(np.stack(truths) - mean).mean(0)  # (3,)
    print(f"{len(errors)} episodes; mean absolute error of the online estimate after exploration step t")
    print(f"{'t':>3s} {'x (mm)':>8s} {'y (mm)':>8s} {'yaw (deg)':>9s}")
    for t in range(err.shape[1]):
        e = err[:, t].mean(0)
        print(f"{t + 1:3d} {e[0] * 1e3:8.1f} {e[1] * 1e3:8.1f} {np.degrees(e[2]):9.2f}")
    print(f"blind {blind[0] * 1e3:6.1f} {blind[1] * 1e3:8.1f} {np.degrees(blind[2]):9.2f}   (training mean)")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 3, figsize=(11, 3))
        steps = np.arange(1, err.shape[1] + 1)
        names, scales = ("x (mm)", "y (mm)", "yaw (deg)"), (1e3, 1e3, 180 / np.pi)
        for i, (ax, name, scale) in enumerate(zip(axes, names, scales, strict=True)):
            ax.plot(steps, err[:, :, i].mean(0) * scale, label="online estimate")
            ax.axhline(blind[i] * scale, ls="--", c="gray", label="training mean")
            ax.set_xlabel("exploration step")
            ax.set_title(f"|error| {name}")
        axes[0].legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()

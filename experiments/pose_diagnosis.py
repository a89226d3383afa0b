"""Why a learned policy misses: how precise the skill must be, how much the exploration tells, how precise the
plans are. The "find out why" of docs/results.md for a task whose numbers fall short (the snap-on).

    python experiments/pose_diagnosis.py --env snap_on --policy outputs/exp/snap_on/runs/seq2seq \
        --dataset outputs/exp/snap_on/data/snap_on_n50 --out outputs/exp/snap_on/diagnosis

Three measurements, written to `diagnosis.md` and `diagnosis.json` in `--out`:

1. **Tolerance of the skill**: the task's oracle skill planned at the true pose plus a known offset in one
   coordinate (x, y in mm, yaw in degrees), `--tolerance-episodes` held-out episodes per offset, the task's
   own exploration first. The widest offsets that still succeed are the precision the plan needs.
2. **Information in the exploration** (snap-on only): a least-squares line through the probe's positions
   while it slides along the rail's lip with contact force > 5 N; its slope gives the rail's yaw. The
   residual after a linear calibration says how precisely the touches alone fix the yaw.
3. **Precision of the plans** (`--policy`, a checkpoint or a folder of seed runs): the planned final
   via-point against the expert's final target from the same exploration, on the training episodes of
   `--dataset` and on as many held-out episodes (the expert's own exploration of seeds 1,000,000..), in each
   of x, y (mm) and yaw (deg): the gap between the two is what the model did not learn from its
   demonstrations.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

import sim_envs
from dataset_tools.reader import read_episodes
from lerobot_seq2seq.harness.checkpoints import LoadedPolicy, load_checkpoint
from lerobot_seq2seq.selection import final_target_deltas
from sim_envs.experts.episode import run_expert_episode

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import checkpoints

UNITS = np.array([1000.0, 1000.0, 180 / np.pi])  # x m -> mm, y m -> mm, yaw rad -> deg
HELD_OUT = 1_000_000  # the evaluation seeds (seq2seq-eval's EVAL_SEED_BASE)
OFFSETS: tuple[tuple[str, int, float], ...] = (
    ("x", 0, 3e-3), ("x", 0, -3e-3), ("x", 0, 6e-3), ("x", 0, -6e-3),
    ("y", 1, 2e-3), ("y", 1, -2e-3), ("y", 1, 3e-3), ("y", 1, -3e-3),
    ("yaw", 2, np.deg2rad(0.5)), ("yaw", 2, np.deg2rad(-0.5)), ("yaw", 2, np.deg2rad(1.0)),
    ("yaw", 2, np.deg2rad(-1.0)), ("yaw", 2, np.deg2rad(1.5)), ("yaw", 2, np.deg2rad(-1.5)),
)  # fmt: skip


class OffsetSkill:
    """The task's skill expert, told a hidden pose off by `offset` (x m, y m, yaw rad)."""

    def __init__(self, skill: Any, offset: np.ndarray) -> None:
        self.skill, self.offset = skill, offset

    def reset(self, obs: np.ndarray, info: dict[str, Any], rng: np.random.Generator) -> None:
        info = {**info, "hidden_state": np.asarray(info["hidden_state"]) + self.offset}
        self.skill.reset(obs, info, rng)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self.skill.act(obs, info)  # type: ignore[no-any-return]

    @property
    def done(self) -> bool:
        return bool(self.skill.done)


def tolerance(task: str, episodes: int) -> list[dict[str, Any]]:
    spec = sim_envs.get_task(task)
    env = spec.make_env()
    rows = []
    for name, axis, value in OFFSETS:
        off = np.zeros(3)
        off[axis] = value
        ok = sum(
            run_expert_episode(env, HELD_OUT + s, skill=OffsetSkill(spec.make_skill(), off)).success
            for s in range(episodes)
        )
        shown = f"{np.rad2deg(value):+.1f} deg" if name == "yaw" else f"{1000 * value:+.0f} mm"
        rows.append({"coordinate": name, "offset": shown, "successes": ok, "n": episodes})
        print(f"skill planned {name} {shown} off: {ok}/{episodes}", flush=True)
    env.close()
    return rows


def slope_yaw(episodes: int) -> dict[str, float]:
    """Snap-on: the rail's yaw from the slope of the probe's track along the lip while in contact."""
    env = sim_envs.get_task("snap_on").make_env()
    est, true = [], []
    for s in range(episodes):
        r = run_expert_episode(env, HELD_OUT + s)
        st = r.states[r.phases == 0]  # (T_e, 18)
        touching = np.flatnonzero(np.linalg.norm(st[:, :3], axis=1) > 5.0)
        slide = st[touching[2:-3]]  # the sliding part of the contact, its first and last steps left out
        if len(slide) < 3:
            continue
        k = np.polyfit(slide[:, 7], slide[:, 6], 1)[0]  # dx/dy of the EE track
        est.append(-np.arctan(k))
        true.append(float(r.hidden_state[2]))
    env.close()
    e, t = np.array(est), np.array(true)
    a = np.c_[e, np.ones_like(e)]
    res = t - a @ np.linalg.lstsq(a, t, rcond=None)[0]
    out = {
        "episodes": len(e),
        "mae_deg": float(np.rad2deg(np.abs(res).mean())),
        "max_deg": float(np.rad2deg(np.abs(res).max())),
    }
    print(
        f"yaw from the touches alone: MAE {out['mae_deg']:.2f} deg, max {out['max_deg']:.2f} deg", flush=True
    )
    return out


def held_out_plan_errors(loaded: LoadedPolicy, task: str, n: int) -> np.ndarray:
    """|planned final via-point - the expert's final target| (n, 3): x mm, y mm, yaw deg, on the expert's
    own explorations of the held-out seeds 1,000,000.. (lerobot_seq2seq.selection.final_target_deltas);
    `loaded`: a harness.checkpoints.LoadedPolicy."""
    env = sim_envs.get_task(task).make_env()
    held = [run_expert_episode(env, HELD_OUT + s) for s in range(n)]
    env.close()
    return np.abs(final_target_deltas(loaded, held))[:, [0, 1, 5]] * UNITS


def plan_errors(ckpt: Path, task: str, dataset: Path, n: int) -> dict[str, Any]:
    """Planned final via-point minus the expert's final target, training vs held-out explorations."""
    train_eps = read_episodes(dataset)[:n]
    train = np.abs(final_target_deltas(load_checkpoint(ckpt), train_eps))[:, [0, 1, 5]] * [
        1000,
        1000,
        180 / np.pi,
    ]
    held = held_out_plan_errors(ckpt, task, n)
    summary = {
        name: {
            "median": np.median(errs, axis=0).round(2).tolist(),
            "p90": np.percentile(errs, 90, axis=0).round(2).tolist(),
        }
        for name, errs in (("training", train), ("held-out", held))
    }
    print(f"{ckpt}: {summary}", flush=True)
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="snap_on")
    ap.add_argument("--policy", type=Path, default=None, help="checkpoint or folder of seed runs")
    ap.add_argument("--dataset", type=Path, default=None, help="the policy's training dataset")
    ap.add_argument("--tolerance-episodes", type=int, default=40)
    ap.add_argument("--plan-episodes", type=int, default=50)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if args.policy is not None and args.dataset is None:
        raise SystemExit("--policy needs --dataset (its training dataset: the plans are compared on it)")
    out: dict[str, Any] = {"env": args.env, "tolerance": tolerance(args.env, args.tolerance_episodes)}
    if args.env == "snap_on":
        out["touch_yaw"] = slope_yaw(60)
    if args.policy is not None:
        out["plans"] = {
            label: plan_errors(ckpt, args.env, args.dataset, args.plan_episodes)
            for label, ckpt in checkpoints(args.policy).items()
        }
    write(args, out)
    return 0


def write(args: argparse.Namespace, out: dict[str, Any]) -> None:
    lines = [
        f"# Why the policy misses on {args.env}",
        "",
        "## Tolerance of the skill (oracle skill, offset pose)",
    ]
    lines += ["", "| coordinate | offset | success |", "|---|---|---|"]
    lines += [f"| {r['coordinate']} | {r['offset']} | {r['successes']}/{r['n']} |" for r in out["tolerance"]]
    if "touch_yaw" in out:
        t = out["touch_yaw"]
        lines += [
            "",
            f"Yaw from the touches alone (a line through the contact track, {t['episodes']} episodes): "
            f"MAE {t['mae_deg']:.2f} deg, max {t['max_deg']:.2f} deg.",
        ]
    if "plans" in out:
        lines += ["", "## Planned final via-point vs the expert's (|error| x mm, y mm, yaw deg)", ""]
        lines += ["| checkpoint | episodes | median | 90th percentile |", "|---|---|---|---|"]
        for label, summary in out["plans"].items():
            for name, s in summary.items():
                lines.append(f"| {label} | {name} | {s['median']} | {s['p90']} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "diagnosis.md").write_text("\n".join(lines) + "\n")
    (args.out / "diagnosis.json").write_text(json.dumps(out, indent=2))
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())

"""Why the snap-on's evaluation episodes fail: each failed episode's final socket pose against the success
criterion (sim_envs/tasks/snap_on.py: latched, within 5 mm of the slot, within 1 deg of the rail's yaw).

    python experiments/failure_modes.py --out outputs/exp/snap_on --variants seq2seq_v040,seq2seq_oracle_v040

Reads evals/<variant folder>/seed*/eval_info.json (seq2seq-eval's per-episode `metrics`: final_yaw_error,
final_pos_error, final_latched) and prints, per variant over its seeds, how many failures miss each
criterion; no simulation.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from sim_envs.tasks.snap_on import MAX_POS_ERROR, MAX_YAW_ERROR

YAW_TOLERANCE = float(MAX_YAW_ERROR)  # rad, the task's yaw criterion
POSITION_TOLERANCE = float(MAX_POS_ERROR)  # m, the task's position criterion


def failure_modes(episodes: list[dict]) -> dict[str, float]:
    """Counts and medians of the failed episodes' final errors (episodes: eval_info.json rows)."""
    failed = [e["metrics"] for e in episodes if not e["success"]]
    won = [e["metrics"] for e in episodes if e["success"]]
    yaw = np.abs([m["final_yaw_error"] for m in failed])
    pos = np.array([m["final_pos_error"] for m in failed])
    latched = np.array([m["final_latched"] >= 0.5 for m in failed], dtype=bool)
    within = (yaw <= YAW_TOLERANCE) & (pos <= POSITION_TOLERANCE)
    yaw_won = np.abs([m["final_yaw_error"] for m in won])
    return {
        "episodes": len(episodes),
        "failures": len(failed),
        "yaw_over_1deg": int((yaw > YAW_TOLERANCE).sum()),
        "position_over_5mm": int((pos > POSITION_TOLERANCE).sum()),
        "not_latched": int((~latched).sum()),
        "not_latched_but_within_yaw_and_position": int((~latched & within).sum()),
        "failures_median_yaw_deg": float(np.degrees(np.median(yaw))) if len(yaw) else math.nan,
        "failures_median_position_mm": float(1000 * np.median(pos)) if len(pos) else math.nan,
        "successes_median_yaw_deg": float(np.degrees(np.median(yaw_won))) if len(yaw_won) else math.nan,
        "successes_p90_yaw_deg": float(np.degrees(np.percentile(yaw_won, 90))) if len(yaw_won) else math.nan,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="an experiment folder (its evals/)")
    ap.add_argument("--variants", required=True, help="comma-separated run folder names under evals/")
    args = ap.parse_args()
    for folder in args.variants.split(","):
        files = sorted((args.out / "evals" / folder).glob("seed*/eval_info.json"))
        if not files:
            raise SystemExit(f"no evals/{folder}/seed*/eval_info.json under {args.out}")
        rows = [r for f in files for r in json.loads(f.read_text())["episodes"]]
        print(f"{folder} ({len(files)} seeds): {json.dumps(failure_modes(rows))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

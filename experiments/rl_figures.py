"""Draw the RL baselines' figures and Fig. 5 from the curves kept in docs/ (one command, no training).

    python experiments/rl_figures.py   # docs/rl_curves/{door_open,snap_on}.png, docs/results/fig5_*.png

Every method's training seeds are one line, their mean with the seeds' range shaded (`seq2seq-rl plot` with
a label repeated per seed); a method run with one seed is its curve with the 95% Wilson band. The imitation
curves (experiments/demos_vs_success.py) pool their seeds' episodes into one interval per point. The curve
lists below are the runs of docs/rl_baselines.md; a missing file is an error naming every missing one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_seq2seq.baselines.curves import plot_curves

ROOT = Path(__file__).resolve().parents[1]
RL = "docs/rl_curves"
SEEDS = ("", "_seed1", "_seed2")  # a method's first seed's file has no suffix

# label -> the curve CSVs of its training seeds
RL_CURVES: dict[str, dict[str, list[str]]] = {
    "door_open": {
        "SAC-MDP (no curriculum, one seed)": [f"{RL}/door_open_sac_mdp_250k.csv"],
        "SAC-MDP + curriculum": [f"{RL}/door_open_sac_mdp_curriculum_seed{s}.csv" for s in range(3)],
        "RMF-RL(sac)": [f"{RL}/door_open_rmf_sac_200k{s}.csv" for s in SEEDS],
        "RMF-RL(td3)": [f"{RL}/door_open_rmf_td3_200k{s}.csv" for s in SEEDS],
        "RMF-RL-IL(sac)": [f"{RL}/door_open_rmf_il_sac_200k{s}.csv" for s in SEEDS],
        "RMF-RL-IL(td3)": [f"{RL}/door_open_rmf_il_td3_400k_seed{s}.csv" for s in range(3)],
        "SQIL": [f"{RL}/door_open_sqil_200k{s}.csv" for s in SEEDS],
    },
    "snap_on": {
        "SAC-MDP": [f"{RL}/snap_on_sac_mdp{s}.csv" for s in SEEDS],
        "RMF-RL(sac)": [f"{RL}/snap_on_rmf_sac_200k{s}.csv" for s in SEEDS],
        "RMF-RL(td3)": [f"{RL}/snap_on_rmf_td3_200k{s}.csv" for s in SEEDS],
        "RMF-RL-IL(sac)": [f"{RL}/snap_on_rmf_il_sac.csv"]
        + [f"{RL}/snap_on_rmf_il_sac_200k{s}.csv" for s in SEEDS[1:]],
        "RMF-RL-IL(td3)": [f"{RL}/snap_on_rmf_il_td3_200k{s}.csv" for s in SEEDS],
        "SQIL": [f"{RL}/snap_on_sqil_200k{s}.csv" for s in SEEDS],
    },
}
IMITATION: dict[str, dict[str, str]] = {
    "door_open": {
        "Seq2Seq, expert demos": "docs/results/curves/door_open_030_plain_seq2seq.csv",
        "Seq2Seq, DAgger data (to 50)": "docs/results/curves/door_open_030_dagger_seq2seq.csv",
    },
    "snap_on": {
        "Seq2Seq, expert demos": "docs/results/curves/snap_on_030_plain_seq2seq.csv",
        "Seq2Seq, DAgger data (to 50)": "docs/results/curves/snap_on_030_dagger_seq2seq.csv",
        # the Oracle keeps rising where Seq2Seq levels off (docs/results.md, "Demonstrations vs success")
        "Seq2Seq-Oracle, expert demos": "docs/results/curves/snap_on_030_plain_seq2seq_oracle.csv",
    },
}
TITLE = {"door_open": "door-open", "snap_on": "snap-on"}


def pairs(task: str, root: Path, with_imitation: bool) -> list[tuple[str, str]]:
    """(label, csv) pairs for plot_curves, the imitation curves first when asked for."""
    out = [(label, str(root / p)) for label, p in IMITATION[task].items()] if with_imitation else []
    out += [(label, str(root / p)) for label, files in RL_CURVES[task].items() for p in files]
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout whose docs/ hold the curves")
    ap.add_argument("--out", type=Path, default=None, help="write the PNGs here (default: into docs/)")
    args = ap.parse_args(argv)
    missing = [p for t in RL_CURVES for _, p in pairs(t, args.root, True) if not Path(p).is_file()]
    if missing:
        raise SystemExit(
            "rl_figures: curve files missing (run or copy them first):\n  " + "\n  ".join(missing)
        )
    for task, name in TITLE.items():
        rl_png = (args.out or args.root / RL) / f"{task}.png"
        fig5 = (args.out or args.root / "docs/results") / f"fig5_{task}.png"
        print("wrote", plot_curves(pairs(task, args.root, False), rl_png, f"{name}: RL baselines"))
        print(
            "wrote",
            plot_curves(pairs(task, args.root, True), fig5, f"{name}: imitation and RL (Fig. 5)", True),
        )


if __name__ == "__main__":
    main()

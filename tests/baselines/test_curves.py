"""The imitation curves of experiments/demos_vs_success.py in the RL curves' format, drawn with them."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from lerobot_seq2seq.baselines.cli import main as rl_main
from lerobot_seq2seq.baselines.curves import read_curve, seed_mean

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))

import demos_vs_success


def _row(method: str, demos: int, seed: int, steps: int, successes: int) -> dict:
    return {"method": method, "variant": "Seq2Seq", "demos": demos, "train_seed": seed,
            "interaction_steps": steps, "successes": successes, "episodes": 200}  # fmt: skip


def test_imitation_points_become_curves_the_rl_plot_reads(tmp_path: Path) -> None:
    rows = [
        _row("plain", 10, 1000, 660, 140), _row("plain", 10, 1001, 660, 130),
        _row("plain", 5, 1000, 326, 90), _row("plain", 5, 1001, 326, 60),
        _row("dagger", 20, 1001, 1700, 150), _row("dagger", 20, 1000, 1634, 124),
    ]  # fmt: skip
    paths = demos_vs_success.write_curves(tmp_path, rows)
    assert sorted(p.name for p in paths) == ["curve_dagger_seq2seq.csv", "curve_plain_seq2seq.csv"]
    plain = read_curve(tmp_path / "curve_plain_seq2seq.csv")
    assert [p.interaction_steps for p in plain] == [326, 660]  # one point per number of demonstrations
    assert [p.episodes for p in plain] == [400, 400]  # the seeds' episodes pooled
    assert plain[0].success_rate == 150 / 400 and plain[0].ci95_low < 0.375 < plain[0].ci95_high
    assert all(math.isnan(p.wall_s) for p in plain)  # not measured for imitation points
    dagger = read_curve(tmp_path / "curve_dagger_seq2seq.csv")
    assert [(p.interaction_steps, p.success_rate) for p in dagger] == [(1634, 0.62), (1700, 0.75)]
    rl = tmp_path / "rl.csv"
    rl.write_text(
        "interaction_steps,success_rate,ci95_low,ci95_high,episodes,wall_s\n10000,0.0,0.0,0.11,30,68.1\n"
    )
    png = tmp_path / "fig5.png"
    code = rl_main(
        ["plot", "--logx", "--png", str(png), "--curve", f"Seq2Seq={paths[0]}", f"--curve=SAC={rl}"]
    )
    assert code == 0 and png.stat().st_size > 10_000


def _curve(path: Path, points: list[tuple[int, float]]) -> Path:
    lines = ["interaction_steps,success_rate,ci95_low,ci95_high,episodes,wall_s"]
    lines += [f"{x},{r},0.0,1.0,30,1.0" for x, r in points]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_label_repeated_per_training_seed_is_drawn_as_their_mean_and_range(tmp_path: Path) -> None:
    seeds = [
        _curve(tmp_path / "s0.csv", [(10, 0.0), (20, 0.5), (30, 0.9)]),
        _curve(tmp_path / "s1.csv", [(10, 0.2), (20, 0.1), (30, 0.3), (40, 0.4)]),  # a longer run
        _curve(tmp_path / "s2.csv", [(10, 0.1), (20, 0.3), (30, 0.0)]),
    ]
    m = seed_mean("SAC", [read_curve(p) for p in seeds])
    assert m.steps == [10, 20, 30] and m.seeds == 3  # only the steps every seed reached
    assert m.mean == pytest.approx([0.1, 0.3, 0.4])
    assert m.low == [0.0, 0.1, 0.0] and m.high == [0.2, 0.5, 0.9]
    png = tmp_path / "seeds.png"
    args = ["plot", "--png", str(png)] + [f"--curve=SAC={p}" for p in seeds] + [f"--curve=one={seeds[0]}"]
    assert rl_main(args) == 0 and png.stat().st_size > 10_000
    late = _curve(tmp_path / "late.csv", [(50, 0.5)])
    with pytest.raises(ValueError, match="share no evaluation step"):
        seed_mean("SAC", [read_curve(seeds[0]), read_curve(late)])
    assert rl_main(["plot", "--png", str(png), f"--curve=SAC={seeds[0]}", f"--curve=SAC={late}"]) != 0


def test_the_rl_figures_are_drawn_from_curves_kept_in_docs(tmp_path: Path) -> None:
    """experiments/rl_figures.py redraws docs' RL figures and Fig. 5 from docs/ alone: every curve it lists
    is there, each method's seeds share their schedule, and a missing curve is named."""
    import rl_figures

    rl_figures.main(["--out", str(tmp_path)])
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["door_open.png", "fig5_door_open.png", "fig5_snap_on.png", "snap_on.png"]
    assert all(len(files) in (1, 3) for task in rl_figures.RL_CURVES.values() for files in task.values())
    empty = tmp_path / "empty"
    (empty / "docs").mkdir(parents=True)
    with pytest.raises(SystemExit, match=r"door_open_rmf_sac_200k_seed1\.csv"):
        rl_figures.main(["--root", str(empty), "--out", str(tmp_path)])

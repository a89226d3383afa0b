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


@pytest.mark.slow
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
    dagger = read_curve(tmp_path / "curve_dagger_seq2seq.csv")  # pooled per number of demos, like plain
    assert [(p.interaction_steps, p.success_rate, p.episodes) for p in dagger] == [(1667, 274 / 400, 400)]
    rl = tmp_path / "rl.csv"
    rl.write_text(
        "interaction_steps,success_rate,ci95_low,ci95_high,episodes,wall_s\n10000,0.0,0.0,0.11,30,68.1\n"
    )
    png = tmp_path / "fig5.png"
    code = rl_main(
        ["plot", "--logx", "--png", str(png), "--curve", f"Seq2Seq={paths[0]}", f"--curve=SAC={rl}"]
    )
    assert code == 0 and png.stat().st_size > 10_000


def test_dagger_data_are_collected_once_and_trained_as_every_variant(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Fig. 8a's DAgger points for Seq2Seq and the Oracle: one collection per seed (by the first variant),
    its dataset, and the dataset as it stood after `--dagger-sizes` demos (its first N episodes), trained
    and evaluated as each variant; the fine-tuned checkpoint after N is evaluated too; a finished
    collection is not run again."""
    import argparse
    import json

    for seed in (1000, 1001):
        out = tmp_path / "dagger" / f"seed{seed}" / "output"
        out.mkdir(parents=True)
        log = [{"demos": n, "interaction_steps": 70 * n + seed - 1000} for n in range(6, 21 + seed - 1000)]
        state = {"stop_reason": "max_demos", "demos": 20 + seed - 1000, "interaction_steps": 1600 + seed,
                 "checkpoint": str(out / "ckpt"), "log": log}  # fmt: skip
        (out / "dagger_state.json").write_text(json.dumps(state))
    trained: list[tuple[str, int, str]] = []
    subsets: list[tuple[str, str, int]] = []
    evaluated: list[str] = []

    def fake_trained(task: str, v: object, seed: int, data: Path, out: Path, steps: int) -> Path:
        trained.append((v.name, seed, data.name))  # type: ignore[attr-defined]
        return out / v.folder / str(seed)  # type: ignore[attr-defined]

    def fake_evaluated(ckpt: Path, task: str, out: Path, episodes: int) -> dict:
        evaluated.append(str(ckpt.relative_to(tmp_path)))
        return {"summary": {"successes": 150 if "oracle" in str(ckpt) else 100, "n_episodes": 200}}

    def fake_subset(src: Path, root: Path, n: int, first: bool, overwrite: bool) -> Path:
        assert first and src.name == "data"
        subsets.append((src.parent.name, root.name, n))
        return root

    def no_collection(*a: object, **k: object) -> None:
        raise AssertionError("a finished DAgger run was collected again")

    monkeypatch.setattr(demos_vs_success, "trained", fake_trained)
    monkeypatch.setattr(demos_vs_success, "evaluated", fake_evaluated)
    monkeypatch.setattr(demos_vs_success, "subset", fake_subset)
    # our module's reference to subprocess, not the standard library's own attribute
    monkeypatch.setattr(demos_vs_success, "subprocess", argparse.Namespace(run=no_collection))
    args = argparse.Namespace(env="door_open", variants=["Seq2Seq", "Seq2Seq-Oracle"], dagger_seeds=2,
                              max_demos=50, finetune_steps=200, steps=1500, eval_episodes=200,
                              dagger_sizes=[10])  # fmt: skip
    rows = demos_vs_success.dagger(args, tmp_path)
    assert subsets == [("seed1000", "data_first010", 10), ("seed1001", "data_first010", 10)]
    assert trained == [
        ("Seq2Seq", 1000, "data_first010"), ("Seq2Seq-Oracle", 1000, "data_first010"),
        ("Seq2Seq", 1000, "data"), ("Seq2Seq-Oracle", 1000, "data"),
        ("Seq2Seq", 1001, "data_first010"), ("Seq2Seq-Oracle", 1001, "data_first010"),
        ("Seq2Seq", 1001, "data"), ("Seq2Seq-Oracle", 1001, "data"),
    ]  # fmt: skip
    assert "dagger/seed1000/output/train/demos_010/checkpoints/last/pretrained_model" in evaluated
    got = [(r["method"], r["variant"], r["demos"], r["interaction_steps"], r["successes"]) for r in rows]
    assert got[:6] == [
        ("dagger (last fine-tune)", "Seq2Seq", 10, 700, 100),
        ("dagger", "Seq2Seq", 10, 700, 100),
        ("dagger", "Seq2Seq-Oracle", 10, 700, 150),
        ("dagger (last fine-tune)", "Seq2Seq", 20, 2600, 100),
        ("dagger", "Seq2Seq", 20, 2600, 100),
        ("dagger", "Seq2Seq-Oracle", 20, 2600, 150),
    ]
    assert [g[2] for g in got[6:]] == [10, 10, 10, 21, 21, 21] and got[6][3] == 701
    args.dagger_sizes = [5]  # the initial expert demos: no DAgger log entry holds 5
    with pytest.raises(SystemExit, match="--dagger-sizes 5: the DAgger run logged datasets of 6-20 demos"):
        demos_vs_success.dagger(args, tmp_path)


@pytest.mark.slow
def test_an_earlier_sweeps_rows_are_drawn_with_this_ones_and_must_agree(tmp_path: Path) -> None:
    """`--include`: plain points of another command (its runs gone) join this sweep's DAgger points in one
    CSV, figure and curves; a point both hold collapses to one; points that disagree are all named and
    nothing is written; `--publish` copies them where docs/ cites them."""
    from lerobot_seq2seq.scripts.stats import SuccessRate

    def row(method: str, variant: str, demos: int, seed: int, successes: int) -> dict:
        return demos_vs_success.point(
            method, variant, demos, seed, 60 * demos, SuccessRate.of(successes, 200)
        )

    earlier = tmp_path / "earlier.csv"
    demos_vs_success.write_csv(
        earlier,
        [row("plain", "Seq2Seq", 20, 1000, 40), row("plain", "Seq2Seq", 20, 1001, 44),
         row("dagger", "Seq2Seq", 50, 1000, 54)],
    )  # fmt: skip
    ours = [row("dagger", "Seq2Seq", 50, 1000, 54), row("dagger", "Seq2Seq-Oracle", 50, 1000, 113)]
    rows = demos_vs_success.merged(ours, [(str(earlier), demos_vs_success.read_rows(earlier))])
    got = [(r["method"], r["variant"], r["demos"], r["train_seed"], r["successes"]) for r in rows]
    assert got == [
        ("plain", "Seq2Seq", 20, 1000, 40), ("plain", "Seq2Seq", 20, 1001, 44),
        ("dagger", "Seq2Seq", 50, 1000, 54), ("dagger", "Seq2Seq-Oracle", 50, 1000, 113),
    ]  # fmt: skip
    assert rows[0]["rate"] == 0.2 and isinstance(rows[0]["interaction_steps"], int)

    wrong = [row("plain", "Seq2Seq", 20, 1000, 41), row("plain", "Seq2Seq", 20, 1001, 43)]
    with pytest.raises(SystemExit, match=r"2 point\(s\) measured twice disagree") as e:
        demos_vs_success.merged(wrong, [(str(earlier), demos_vs_success.read_rows(earlier))])
    assert "successes 41 (this sweep) against 40" in str(e.value) and "'train_seed': 1001" in str(e.value)

    bad = tmp_path / "bad.csv"
    bad.write_text(earlier.read_text().replace(",40,200,", ",forty,200,").replace(",44,200,", ",,200,"))
    with pytest.raises(SystemExit, match=r"line 2: .*forty.*; line 3:"):
        demos_vs_success.read_rows(bad)
    with pytest.raises(SystemExit, match=r"it lacks method, variant, demos, train_seed, successes, rate$"):
        demos_vs_success.read_rows(_curve(tmp_path / "rl.csv", [(10, 0.0)]))

    out = tmp_path / "sweep"
    out.mkdir()
    demos_vs_success.write_csv(out / "demos_vs_success.csv", rows)
    demos_vs_success.plot(out / "demos_vs_success.png", "door_open", rows)
    curves = demos_vs_success.write_curves(out, rows)
    written = demos_vs_success.publish(tmp_path / "repo", "door_open_x", out, curves)
    assert sorted(p.relative_to(tmp_path / "repo").as_posix() for p in written) == [
        "docs/results/curves/door_open_x_dagger_seq2seq.csv",
        "docs/results/curves/door_open_x_dagger_seq2seq_oracle.csv",
        "docs/results/curves/door_open_x_plain_seq2seq.csv",
        "docs/results/demos_vs_success_door_open_x.csv",
        "docs/results/demos_vs_success_door_open_x.png",
    ]
    assert demos_vs_success.read_rows(written[0]) == rows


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


@pytest.mark.slow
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

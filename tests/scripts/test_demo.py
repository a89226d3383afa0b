"""The main job end to end, tiny: 2 demos, a few lerobot-train steps per policy, 2 evaluation episodes, a
replay with the Oracle's online estimate."""

from __future__ import annotations

import json

import pytest

from lerobot_seq2seq.scripts.demo import main


@pytest.mark.slow
def test_demo_runs_end_to_end_on_the_door(tmp_path, capsys):
    out = tmp_path / "demo"
    args = ["--episodes", "2", "--steps", "4", "--batch-size", "4", "--eval-episodes", "2", "--n-envs", "2"]
    rc = main([*args, "--output-dir", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Seq2Seq on door_open, 2 demos, 4 steps: success " in printed
    assert "Seq2Seq-Oracle on door_open, 2 demos, 4 steps: success " in printed
    demo = json.loads((out / "demo_summary.json").read_text())
    summary = demo["summary"]
    assert summary["n_episodes"] == 2 and 0.0 <= summary["ci95_low"] <= summary["ci95_high"] <= 1.0
    info = json.loads((out / "eval" / "eval_info.json").read_text())
    assert len(info["episodes"]) == 2
    for train in ("train", "train_oracle"):
        assert (out / train / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
    assert (out / "episode.rrd").stat().st_size > 0
    # the replay is the Oracle's: its latent is compared with the true pose (the mission's latent error)
    assert demo["replay"]["policy"] == "Seq2Seq-Oracle"
    assert "latent error after the last exploration step" in demo["replay"]["latent_status"]
    # refuses to clobber an earlier run
    assert main(["--output-dir", str(out)]) == 1


@pytest.mark.slow
def test_demo_runs_the_snap_on_task(tmp_path, capsys):
    out = tmp_path / "demo_snap"
    args = ["--env", "snap_on", "--episodes", "2", "--steps", "2", "--batch-size", "4", "--eval-episodes"]
    rc = main([*args, "2", "--n-envs", "2", "--no-oracle", "--no-replay", "--output-dir", str(out)])
    assert rc == 0
    assert "Seq2Seq on snap_on, 2 demos, 2 steps: success " in capsys.readouterr().out
    info = json.loads((out / "eval" / "eval_info.json").read_text())
    assert info["config"]["env"] == "snap_on" and "final_latched" in info["episodes"][0]["metrics"]


def test_demo_refuses_an_unknown_task(tmp_path, capsys):
    assert main(["--env", "nope", "--output-dir", str(tmp_path / "x")]) == 1
    assert "--env 'nope' is not a task; expected one of door_open, snap_on" in capsys.readouterr().out

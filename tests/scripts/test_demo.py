"""The main job end to end, tiny: 2 demos, a few lerobot-train steps, 2 evaluation episodes, a replay."""

from __future__ import annotations

import json

from lerobot_seq2seq.scripts.demo import main


def test_demo_runs_end_to_end_on_the_door(tmp_path, capsys):
    out = tmp_path / "demo"
    args = ["--episodes", "2", "--steps", "4", "--batch-size", "4", "--eval-episodes", "2", "--n-envs", "2"]
    rc = main([*args, "--output-dir", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Seq2Seq on door-open, 2 demos, 4 steps: success " in printed
    summary = json.loads((out / "demo_summary.json").read_text())["summary"]
    assert summary["n_episodes"] == 2 and 0.0 <= summary["ci95_low"] <= summary["ci95_high"] <= 1.0
    info = json.loads((out / "eval" / "eval_info.json").read_text())
    assert len(info["episodes"]) == 2
    assert (out / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
    assert (out / "episode.rrd").stat().st_size > 0
    # refuses to clobber an earlier run
    assert main(["--output-dir", str(out)]) == 1

"""configs/ is generated from lerobot_seq2seq/train_configs.py: the files are exactly what it writes, for
every task of the registry and every variant, and a hand edit or a missing file is found."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_seq2seq import train_configs as tc
from sim_envs.tasks.registry import task_names


def test_the_shipped_configs_are_the_generated_ones():
    assert tc.stale() == [], "configs/ is stale: run `python -m lerobot_seq2seq.train_configs`"
    names = {p.name for p in tc.CONFIGS_DIR.glob("*.json")}
    assert names == {f"{t}_{c.variant}.json" for t in tc.shipped_tasks() for c in tc.TRAIN_CONFIGS}
    assert {"door_open", "snap_on"} <= set(tc.shipped_tasks()) <= set(task_names())


def test_a_hand_edit_or_a_stray_file_is_reported(tmp_path: Path):
    tc.write(tmp_path)
    assert tc.stale(tmp_path) == []
    path = tmp_path / "snap_on_seq2seq.json"
    cfg = json.loads(path.read_text())
    cfg["steps"] = 1500
    path.write_text(json.dumps(cfg, indent=2) + "\n")
    (tmp_path / "door_open_act.json").unlink()
    (tmp_path / "door_open_mine.json").write_text("{}\n")
    assert tc.stale(tmp_path) == [
        "door_open_act.json",
        "door_open_mine.json (not generated)",
        "snap_on_seq2seq.json",
    ]


def test_the_tasks_differ_only_in_the_dataset():
    for c in tc.TRAIN_CONFIGS:
        door, snap = c.for_task("door_open"), c.for_task("snap_on")
        assert door["dataset"] != snap["dataset"]
        assert {**door, "dataset": None} == {**snap, "dataset": None}
        assert door["save_freq"] == door["steps"]  # one checkpoint, at the end

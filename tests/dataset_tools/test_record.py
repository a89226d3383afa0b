"""`record`: values equal the env's, failed rollouts, Ctrl-C and kill then --resume, checkpoints, videos,
randomization levels."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from dataset_tools import cli, schema
from dataset_tools import record as rec_mod
from dataset_tools.reader import data_files
from dataset_tools.record import RecordError, make_env, record
from dataset_tools.validate import validate
from dataset_tools.writer import CHECKPOINT_FILE, restore_checkpoint
from lerobot_seq2seq.harness.tasks import TaskError
from sim_envs.tasks import task_names

from .conftest import FakeEnv, fake_expert, window_dataset


def _values_equal_env(root, expert_calls_seeds, kept_seeds):
    ds = LeRobotDataset("local/x", root=root, video_backend="pyav")
    assert ds.num_episodes == len(kept_seeds)
    ref = fake_expert()
    i = 0
    for ep_idx, s in enumerate(kept_seeds):
        r = ref(FakeEnv(), s)
        for t in range(len(r.states)):
            item = ds[i]
            assert int(item["episode_index"]) == ep_idx
            np.testing.assert_array_equal(item[schema.OBS_STATE].numpy(), r.states[t])
            np.testing.assert_array_equal(item[schema.ACTION].numpy(), r.actions[t])
            assert float(item[schema.PHASE]) == r.phases[t]
            np.testing.assert_array_equal(item[schema.HIDDEN_STATE].numpy(), r.hidden_state)
            i += 1
    assert i == len(ds)


@pytest.mark.slow
def test_record_values_equal_what_the_env_returned(tmp_path):
    exp = fake_expert(fail_seeds={11})
    root = record("door_open", 4, tmp_path / "ds", seed=10, expert=exp, env=FakeEnv(), progress=False)
    assert exp.calls == [10, 11, 12, 13, 14]  # seed 11 failed and was left out
    _values_equal_env(root, exp.calls, [10, 12, 13, 14])
    side = schema.read_episode_sidecar(root)
    assert [r["seed"] for r in side] == [10, 12, 13, 14] and all(r["success"] for r in side)
    assert validate(root).ok
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no .partial left
    assert not (root / CHECKPOINT_FILE).exists()  # a finished dataset carries no checkpoint record
    assert schema.CONTEXT not in LeRobotDataset("local/x", root=root, video_backend="pyav").features
    ds, L, _ = window_dataset(root)
    assert ds[0][schema.ACTION].shape == (2 * L - 1, 6)


@pytest.mark.slow
def test_record_streams_into_checkpointed_segments(tmp_path):
    """No rewrite at the end: the dataset is the partial folder, one data file per checkpoint segment."""
    root = record("door_open", 5, tmp_path / "ds", expert=fake_expert(), env=FakeEnv(), progress=False,
                  checkpoint_every=2)  # fmt: skip
    assert len(data_files(root)) == 3  # episodes 0-1, 2-3, 4
    _values_equal_env(root, None, [0, 1, 2, 3, 4])
    assert validate(root).ok
    with pytest.raises(RecordError, match=re.escape("--checkpoint-every 0, expected >= 1")):
        record("door_open", 1, tmp_path / "x", expert=fake_expert(), env=FakeEnv(), checkpoint_every=0)


def test_record_keep_failed_flags_them(tmp_path):
    exp = fake_expert(fail_seeds={1})
    root = record(
        "door_open", 3, tmp_path / "ds", seed=0, keep_failed=True, expert=exp, env=FakeEnv(), progress=False
    )
    assert [r["success"] for r in schema.read_episode_sidecar(root)] == [True, False, True]


@pytest.mark.slow
def test_interrupt_then_resume(tmp_path):
    root = tmp_path / "ds"
    with pytest.raises(KeyboardInterrupt):
        record(
            "door_open", 5, root, seed=0, expert=fake_expert(interrupt_at=3), env=FakeEnv(), progress=False
        )
    partial = tmp_path / "ds.partial"
    assert not root.exists()
    saved = LeRobotDataset("local/ds", root=partial, video_backend="pyav")  # loadable as is
    assert saved.num_episodes == 3
    with pytest.raises(RecordError, match=re.escape("an interrupted recording exists at")):
        record("door_open", 5, root, seed=0, expert=fake_expert(), env=FakeEnv(), progress=False)
    with pytest.raises(RecordError, match=re.escape("--resume with seed=1, but the interrupted recording")):
        record("door_open", 5, root, seed=1, resume=True, expert=fake_expert(), env=FakeEnv(), progress=False)
    exp = fake_expert()
    record("door_open", 5, root, seed=0, resume=True, expert=exp, env=FakeEnv(), progress=False)
    assert exp.calls == [3, 4]  # continues with the next seeds
    assert not partial.exists()
    _values_equal_env(root, None, [0, 1, 2, 3, 4])
    # same bytes of values as an uninterrupted recording
    straight = record(
        "door_open", 5, tmp_path / "straight", seed=0, expert=fake_expert(), env=FakeEnv(), progress=False
    )
    a = LeRobotDataset("l/a", root=root, video_backend="pyav").hf_dataset.with_format("numpy")
    b = LeRobotDataset("l/b", root=straight, video_backend="pyav").hf_dataset.with_format("numpy")
    np.testing.assert_array_equal(a[schema.OBS_STATE], b[schema.OBS_STATE])


KILLED_RECORDING = """
import os, signal
from tests.dataset_tools.conftest import FakeEnv, fake_expert
from dataset_tools.record import record

inner = fake_expert()

def expert(env, seed):
    if seed == 5:  # killed (no Python cleanup) after 5 saved episodes, 4 of them checkpointed
        os.kill(os.getpid(), signal.SIGKILL)
    return inner(env, seed)

record("door_open", 7, {root!r}, expert=expert, env=FakeEnv(), progress=False, checkpoint_every=2)
"""


@pytest.mark.slow
def test_kill_between_checkpoints_loses_only_the_unsaved_episodes(tmp_path):
    root = tmp_path / "ds"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    res = subprocess.run(
        [sys.executable, "-c", KILLED_RECORDING.format(root=str(root))],
        cwd=Path(__file__).resolve().parents[2],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == -9, res.stderr[-2000:]
    partial = tmp_path / "ds.partial"
    assert restore_checkpoint(partial)  # the fifth episode was half-way into a new segment: rolled back
    assert LeRobotDataset("l/p", root=partial, video_backend="pyav").num_episodes == 4
    assert [r["seed"] for r in schema.read_episode_sidecar(partial)] == [0, 1, 2, 3]
    exp = fake_expert()
    record("door_open", 7, root, resume=True, expert=exp, env=FakeEnv(), progress=False, checkpoint_every=2)
    assert exp.calls == [4, 5, 6]  # the episode lost to the kill is recorded again, then the rest
    _values_equal_env(root, None, list(range(7)))
    assert validate(root).ok


def test_resume_of_a_recording_that_saved_nothing(tmp_path):
    (tmp_path / "ds.partial").mkdir()
    with pytest.raises(RecordError, match=re.escape("the interrupted recording at")):
        record("door_open", 2, tmp_path / "ds", resume=True, expert=fake_expert(), env=FakeEnv())
    with pytest.raises(RecordError, match=re.escape("nothing to resume: no interrupted recording at")):
        record("door_open", 2, tmp_path / "other", resume=True, expert=fake_expert(), env=FakeEnv())


def test_cli_interrupt_exit_code_and_message(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rec_mod, "make_env", lambda name, render=False, randomize="off": FakeEnv())
    monkeypatch.setattr(rec_mod, "default_expert", lambda: fake_expert(interrupt_at=2))
    rc = cli.main(
        ["record", "--env", "door_open", "--episodes", "4", "--root", str(tmp_path / "ds"), "--no-progress"]
    )
    assert rc == 130
    assert "rerun the same command with --resume" in capsys.readouterr().err
    monkeypatch.setattr(rec_mod, "default_expert", lambda: fake_expert())
    rc = cli.main(
        [
            "record",
            "--env",
            "door_open",
            "--episodes",
            "4",
            "--root",
            str(tmp_path / "ds"),
            "--resume",
            "--no-progress",
        ]
    )
    assert rc == 0
    assert LeRobotDataset("l/x", root=tmp_path / "ds", video_backend="pyav").num_episodes == 4


def test_unknown_env_lists_available(tmp_path, capsys):
    expected = f"--env 'nope' is not a task; expected one of {', '.join(task_names())}"
    with pytest.raises(TaskError, match=re.escape(expected)):
        make_env("nope")
    rc = cli.main(["record", "--env", "nope", "--episodes", "1", "--root", str(tmp_path / "ds")])
    err = capsys.readouterr().err
    assert rc == 1 and expected in err
    assert not (tmp_path / "ds").exists()


def test_record_existing_target_refused(tmp_path):
    (tmp_path / "ds").mkdir()
    with pytest.raises(FileExistsError, match=re.escape("already exists; pass --overwrite")):
        record("door_open", 1, tmp_path / "ds", expert=fake_expert(), env=FakeEnv(), progress=False)


@pytest.mark.slow
def test_record_with_video(tmp_path):
    pytest.importorskip("av")
    root = record(
        "door_open", 2, tmp_path / "ds", videos=True, expert=fake_expert(), env=FakeEnv(), progress=False
    )
    ds = LeRobotDataset("local/ds", root=root, video_backend="pyav")
    assert rec_mod.IMAGE_KEY in ds.meta.video_keys
    item = ds[1]
    assert item[rec_mod.IMAGE_KEY].shape == (3, 64, 64)
    assert validate(root).ok


@pytest.mark.skipif("door_open" not in task_names(), reason="sim_envs does not register door_open yet")
@pytest.mark.slow
def test_record_real_sim(tmp_path):
    from sim_envs.experts import run_expert_episode

    root = record("door_open", 2, tmp_path / "ds", seed=0, keep_failed=True, progress=False)
    side = schema.read_episode_sidecar(root)
    ds = LeRobotDataset("local/ds", root=root, video_backend="pyav")
    env = make_env("door_open")
    i = 0
    for ep_idx, row in enumerate(side):
        r = run_expert_episode(env, row["seed"])
        assert bool(r.success) == row["success"]
        for t in range(len(r.states)):
            item = ds[i]
            assert int(item["episode_index"]) == ep_idx
            np.testing.assert_array_equal(item[schema.OBS_STATE].numpy(), r.states[t])
            np.testing.assert_array_equal(item[schema.ACTION].numpy(), r.actions[t])
            assert float(item[schema.PHASE]) == r.phases[t]
            i += 1
    assert i == len(ds)
    assert validate(root).ok


# ── randomization levels ────────────────────────────────────────────────────────────────────────────────


def _frames(root):
    ds = LeRobotDataset("l/x", root=root, video_backend="pyav").hf_dataset.with_format("numpy")
    return {
        k: np.asarray(ds[k]) for k in (schema.OBS_STATE, schema.ACTION, schema.HIDDEN_STATE, "episode_index")
    }


@pytest.mark.skipif("door_open" not in task_names(), reason="sim_envs does not register door_open yet")
@pytest.mark.slow
def test_record_under_a_randomization_level(tmp_path):
    """Same seeds under "bias": same hidden states and (scripted) actions, the wrench shifted by a constant
    per episode (a different one each episode), pose and velocity untouched; the sidecar names the level."""
    off = record("door_open", 2, tmp_path / "off", seed=0, keep_failed=True, progress=False)
    bias = record(
        "door_open", 2, tmp_path / "bias", seed=0, keep_failed=True, progress=False, randomize="bias"
    )
    assert json.loads((bias / schema.DATASET_SIDECAR).read_text())["randomize"] == "bias"
    assert json.loads((off / schema.DATASET_SIDECAR).read_text())["randomize"] == "off"
    side_off, side_bias = schema.read_episode_sidecar(off), schema.read_episode_sidecar(bias)
    assert [r["seed"] for r in side_off] == [r["seed"] for r in side_bias] == [0, 1]
    assert [r["hidden_state"] for r in side_off] == [r["hidden_state"] for r in side_bias]
    a, b = _frames(off), _frames(bias)
    np.testing.assert_array_equal(a["episode_index"], b["episode_index"])
    np.testing.assert_array_equal(a[schema.HIDDEN_STATE], b[schema.HIDDEN_STATE])
    np.testing.assert_array_equal(a[schema.ACTION], b[schema.ACTION])
    np.testing.assert_array_equal(a[schema.OBS_STATE][:, 6:], b[schema.OBS_STATE][:, 6:])  # pose, velocity
    offsets = []
    for e in (0, 1):
        d = (b[schema.OBS_STATE] - a[schema.OBS_STATE])[a["episode_index"] == e, :6]  # (T, 6) wrench shift
        np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), atol=1e-5)  # constant in the episode
        assert np.abs(d[0, :3]).max() > 0.1  # N: a real offset (std 1.5 N per axis)
        offsets.append(d[0])
    assert not np.allclose(offsets[0], offsets[1])  # drawn per episode
    assert validate(bias).ok


class BiasedFakeEnv(FakeEnv):
    """A stand-in env that says it is randomized at level "bias" (as a task env made with it does)."""

    def __init__(self) -> None:
        from sim_envs.randomization import parse

        super().__init__()
        self.randomization = parse("bias")


def test_resume_refuses_another_randomization_level(tmp_path):
    root = tmp_path / "ds"
    with pytest.raises(KeyboardInterrupt):
        record("door_open", 4, root, expert=fake_expert(interrupt_at=2), env=BiasedFakeEnv(), progress=False,
               randomize="bias")  # fmt: skip
    with pytest.raises(
        RecordError,
        match=re.escape(
            f"--resume with randomize='off', but the interrupted recording at {tmp_path / 'ds.partial'} used "
            "randomize='bias': pass the same options"
        ),
    ):
        record("door_open", 4, root, resume=True, expert=fake_expert(), env=FakeEnv(), progress=False)
    # a caller's env must be randomized as asked
    with pytest.raises(RecordError, match=re.escape("--randomize 'bias', but the env passed to record is ")):
        record("door_open", 4, root, resume=True, expert=fake_expert(), env=FakeEnv(), randomize="bias")
    exp = fake_expert()
    record("door_open", 4, root, resume=True, expert=exp, env=BiasedFakeEnv(), progress=False,
           randomize="bias")  # fmt: skip
    assert exp.calls == [2, 3]
    assert json.loads((root / schema.DATASET_SIDECAR).read_text())["randomize"] == "bias"


def test_cli_randomize_flag(tmp_path, monkeypatch, capsys):
    asked: list[str] = []

    def make(name, render=False, randomize="off"):
        asked.append(randomize)
        return FakeEnv()

    monkeypatch.setattr(rec_mod, "make_env", make)
    monkeypatch.setattr(rec_mod, "default_expert", lambda: fake_expert())
    base = ["record", "--env", "door_open", "--episodes", "2", "--no-progress", "--root"]
    assert cli.main([*base, str(tmp_path / "ds"), "--randomize", "bias,latency"]) == 0
    assert asked == ["bias,latency"]
    assert json.loads((tmp_path / "ds" / schema.DATASET_SIDECAR).read_text())["randomize"] == "bias,latency"
    with pytest.raises(SystemExit) as exit_info:  # an unknown factor is a bad command line
        cli.main([*base, str(tmp_path / "other"), "--randomize", "bais"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "argument --randomize: randomization 'bais': unknown factor(s) ['bais']; expected 'off', " in err
    assert "noise, bias, drift" in err and not (tmp_path / "other").exists()
    with pytest.raises(RecordError, match=re.escape("--randomize: randomization 'bais': unknown factor(s)")):
        record("door_open", 1, tmp_path / "x", expert=fake_expert(), env=FakeEnv(), randomize="bais")

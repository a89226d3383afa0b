"""observation.context: written, read back, refused when too short, validated, added to old datasets."""

from __future__ import annotations

import json
import re

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from dataset_tools import cli, schema
from dataset_tools import record as rec_mod
from dataset_tools.errors import DatasetInputError
from dataset_tools.info import format_summary, summarize
from dataset_tools.reader import data_files, load_context, load_frames
from dataset_tools.record import RecordError, record
from dataset_tools.subset import subset
from dataset_tools.validate import validate
from dataset_tools.writer import EpisodeWriter, write_episodes

from .conftest import FakeEnv, fake_expert, make_episode
from .test_convert import tabular_mapping, truth, write_csvs, write_mapping

W = schema.CONTEXT_FRAMES * schema.CONTEXT_CHANNELS  # 2600


def _info(root):
    return json.loads((root / "meta" / "info.json").read_text())


def _contexts_match(root, episodes, L):
    """Every frame's stored context is episode_context of its own episode."""
    df = load_frames(root, exclude=(schema.CONTEXT,))
    ctx = load_context(root, L * schema.CONTEXT_CHANNELS)  # (N, L * C)
    assert ctx.shape == (sum(len(e["states"]) for e in episodes), L * schema.CONTEXT_CHANNELS)
    for i, e in enumerate(episodes):
        rows = np.flatnonzero(df["episode_index"].to_numpy() == i)
        want = schema.episode_context(e["states"], e["actions"], e["phases"], L)
        np.testing.assert_array_equal(ctx[rows], np.broadcast_to(want, (len(rows), want.size)))


def _set_context_value(root, row, column, value):
    """Overwrite one number of one frame's context in the parquet file (pyarrow, schema kept)."""
    f = data_files(root)[0]
    t = pq.read_table(f)
    col = t.column(schema.CONTEXT).combine_chunks()
    values = col.flatten().to_numpy().copy().reshape(len(t), -1)
    values[row, column] = value
    new = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=pa.float32()), values.shape[1])
    t = t.set_column(t.schema.get_field_index(schema.CONTEXT), t.schema.field(schema.CONTEXT), new)
    pq.write_table(t, f)


def test_written_context_is_the_episode_on_every_frame(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes, repo_id="local/test")
    ft = _info(root)["features"][schema.CONTEXT]
    assert ft["dtype"] == "float32" and tuple(ft["shape"]) == (W,)
    _contexts_match(root, episodes, schema.CONTEXT_FRAMES)
    ds = LeRobotDataset("local/test", root=root, video_backend="pyav")  # no delta window: one frame each
    lengths = [len(e["states"]) for e in episodes]
    for i in (0, lengths[0] - 1, lengths[0], len(ds) - 1):  # first/last frame of episodes 0, 1 and 3
        item = ds[i]
        e = episodes[int(item["episode_index"])]
        assert tuple(item[schema.CONTEXT].shape) == (W,)
        ctx = item[schema.CONTEXT].numpy().reshape(schema.CONTEXT_FRAMES, schema.CONTEXT_CHANNELS)  # (L, C)
        T = len(e["states"])
        np.testing.assert_array_equal(ctx[:T, schema.CONTEXT_STATE], e["states"])
        np.testing.assert_array_equal(ctx[:T, schema.CONTEXT_ACTION], e["actions"])
        np.testing.assert_array_equal(ctx[:T, schema.CONTEXT_PHASE], e["phases"])
        assert (ctx[:T, schema.CONTEXT_VALID] == 1).all() and (ctx[T:] == 0).all()
    assert tuple(np.shape(ds.meta.stats[schema.CONTEXT]["mean"])) == (W,)
    assert validate(root).ok


def test_context_frames_sets_the_shape(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes, context_frames=19)  # the longest episode: 19 frames
    assert tuple(_info(root)["features"][schema.CONTEXT]["shape"]) == (19 * schema.CONTEXT_CHANNELS,)
    _contexts_match(root, episodes, 19)
    assert validate(root).ok
    assert summarize(root)["context_frames"] == 19
    assert "context      observation.context: L = 19 frames x 26 channels" in format_summary(summarize(root))


def test_no_context(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes, context_frames=None)
    assert schema.CONTEXT not in _info(root)["features"]
    assert schema.CONTEXT not in LeRobotDataset("local/x", root=root, video_backend="pyav")[0]
    assert validate(root).ok  # optional
    assert summarize(root)["context_frames"] is None
    assert "context      none" in format_summary(summarize(root))


def test_too_long_episode_refused_and_nothing_written(tmp_path, episodes):
    with pytest.raises(DatasetInputError) as ei:
        write_episodes(tmp_path / "ds", episodes, context_frames=12)  # lengths 10, 13, 16, 19
    msg = str(ei.value)
    assert "(3 problem(s))" in msg
    assert (
        "episode 3, row -, field 'observation.context': 19 frames, more than the 12 an episode context "
        "(observation.context) holds: expected at most 12 frames per episode; pass --context-frames 19" in msg
    )
    assert "episode 1, row -, field 'observation.context': 13 frames" in msg
    assert list(tmp_path.iterdir()) == []
    w = EpisodeWriter(tmp_path / "w", context_frames=12)
    with pytest.raises(DatasetInputError, match=re.escape("13 frames, more than the 12")):
        w.add(episodes[1])
    assert not (tmp_path / "w").exists()


def test_appending_keeps_the_datasets_context(tmp_path, episodes):
    root = tmp_path / "ds"
    w = EpisodeWriter(root, context_frames=20)
    w.add(episodes[0])
    w.checkpoint()
    w2 = EpisodeWriter(root)  # asks for the default, gets the dataset's
    assert w2.context_frames == 20
    w2.add(episodes[1])
    w2.checkpoint()
    _contexts_match(root, episodes[:2], 20)
    none = tmp_path / "none"
    w = EpisodeWriter(none, context_frames=None)
    w.add(episodes[0])
    w.checkpoint()
    assert EpisodeWriter(none).context_frames is None


def test_validate_catches_a_corrupted_frame(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes)
    start = len(episodes[0]["states"]) + len(episodes[1]["states"])  # episode 2 starts here
    # episode 2, frame 5: context row 3, channel 'fz' (2)
    _set_context_value(root, start + 5, 3 * schema.CONTEXT_CHANNELS + 2, 123.0)
    rep = validate(root)
    assert len(rep.problems) == 1, rep.problems
    p = rep.problems[0]
    assert (p.episode, p.row, p.field) == ("2", "5", schema.CONTEXT)
    assert p.message.startswith("context row 3 'fz' is 123, expected ")
    assert "1 of 16 frame(s) differ" in p.message
    assert (
        "1 problem(s)" in rep.table()
        and "      2     16       5    11     yes    yes 1 problem(s)" in rep.table()
    )


def test_validate_catches_a_corrupted_padding_row_and_valid_flag(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes)
    T0 = len(episodes[0]["states"])
    _set_context_value(root, 0, (T0 - 1) * schema.CONTEXT_CHANNELS + schema.CONTEXT_VALID, 0.0)
    _set_context_value(root, T0 + 2, 50 * schema.CONTEXT_CHANNELS + 7, np.nan)  # a padding row of episode 1
    msgs = [(p.episode, p.row, p.message.split(":")[0]) for p in validate(root).problems]
    assert msgs == [
        ("0", "0", f"context row {T0 - 1} 'valid' is 0, expected 1"),
        ("1", "2", "context row 50 'y' is nan, expected 0"),
    ]


def test_validate_wrong_context_shape(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes)
    info_path = root / "meta" / "info.json"
    info = _info(root)
    info["features"][schema.CONTEXT]["shape"] = [W + 1]
    info_path.write_text(json.dumps(info))
    assert [str(p) for p in validate(root).problems] == [
        f"{info_path}: episode -, row -, field 'observation.context': float32 ({W + 1},), expected float32 "
        "(L * 26,) with L >= 1 frames"
    ]
    info["features"][schema.CONTEXT]["shape"] = [W]
    info["features"][schema.CONTEXT]["dtype"] = "float64"
    info_path.write_text(json.dumps(info))
    assert [p.message for p in validate(root).problems] == [f"float64 ({W},), expected float32 ({W},)"]
    # a consistent-looking L = 50 that the rows do not have
    info["features"][schema.CONTEXT] = {"dtype": "float32", "shape": [50 * 26], "names": None}
    info_path.write_text(json.dumps(info))
    (p,) = validate(root).problems
    assert p.field == schema.CONTEXT and "has 2600 values, expected 1300 numbers" in p.message


def test_validate_episode_longer_than_the_context(tmp_path, episodes):
    """A dataset whose context holds 10 frames (rows truncated by hand) but whose episodes are longer."""
    root = write_episodes(tmp_path / "ds", episodes, context_frames=20)
    f = data_files(root)[0]
    t = pq.read_table(f)
    values = t.column(schema.CONTEXT).combine_chunks().flatten().to_numpy().reshape(len(t), -1)[:, :260]
    new = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=pa.float32()), 260)
    t = t.set_column(t.schema.get_field_index(schema.CONTEXT), pa.field(schema.CONTEXT, new.type), new)
    pq.write_table(t, f)
    info = _info(root)
    info["features"][schema.CONTEXT]["shape"] = [260]
    (root / "meta" / "info.json").write_text(json.dumps(info))
    probs = validate(root).problems
    assert [(p.episode, p.field) for p in probs] == [(str(i), schema.CONTEXT) for i in (1, 2, 3)]
    assert probs[0].message.startswith(
        "13 frames, more than the 10 the episode context holds: expected at most 10 frames per episode; "
        "rewrite the dataset with `seq2seq-dataset add-context SRC --out DST --context-frames 13`"
    )


def test_add_context_upgrades_an_old_dataset(tmp_path, capsys):
    rng = np.random.default_rng(5)
    eps = [make_episode(rng, T=10 + i, k=3, seed=40 + i, success=i != 2) for i in range(5)]
    src = write_episodes(tmp_path / "old", eps, context_frames=None, dataset_info={"env": "door_open"})
    dst = tmp_path / "new"
    assert cli.main(["add-context", str(src), "--out", str(dst), "--no-progress"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {dst}"
    rep = validate(dst)
    assert rep.ok, rep.problems
    assert tuple(_info(dst)["features"][schema.CONTEXT]["shape"]) == (W,)
    _contexts_match(dst, eps, schema.CONTEXT_FRAMES)
    a, b = load_frames(src), load_frames(dst, exclude=(schema.CONTEXT,))
    assert list(a.columns) == list(b.columns)
    for k in a.columns:
        np.testing.assert_array_equal(np.stack(a[k].to_numpy()), np.stack(b[k].to_numpy()), err_msg=k)
    assert (dst / schema.EPISODES_SIDECAR).read_text() == (src / schema.EPISODES_SIDECAR).read_text()
    si = json.loads((src / schema.DATASET_SIDECAR).read_text())
    di = json.loads((dst / schema.DATASET_SIDECAR).read_text())
    assert di.pop("add_context") == {
        "source": str(src),
        "context_frames": schema.CONTEXT_FRAMES,
        "source_context_frames": None,
    }
    assert di == si
    ia, ib = _info(src), _info(dst)
    del ib["features"][schema.CONTEXT]
    assert {k: v for k, v in ia.items() if k != "data_files_size_in_mb"} == {
        k: v for k, v in ib.items() if k != "data_files_size_in_mb"
    }
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new", "old"]  # no temporary folder left
    # a second run refuses the existing target, then replaces it (here: rebuilt with L = 14)
    assert cli.main(["add-context", str(src), "--out", str(dst), "--no-progress"]) == 1
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    args = ["add-context", str(dst), "--out", str(dst), "--overwrite", "--context-frames", "14"]
    assert cli.main([*args, "--no-progress"]) == 0  # in place
    assert tuple(_info(dst)["features"][schema.CONTEXT]["shape"]) == (14 * 26,)
    assert validate(dst).ok


def test_add_context_too_small_writes_nothing(tmp_path, episodes, capsys):
    src = write_episodes(tmp_path / "old", episodes, context_frames=None)
    rc = cli.main(["add-context", str(src), "--out", str(tmp_path / "new"), "--context-frames", "15"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "16 frames, more than the 15" in err and "pass --context-frames 19" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]
    with pytest.raises(SystemExit) as e:
        cli.build_parser().parse_args(["add-context", str(src), "--out", "x", "--context-frames", "0"])
    assert e.value.code == 2
    assert "'0', expected a whole number >= 1" in capsys.readouterr().err


def _flags_do_what_they_say(command: list[str], tmp_path, n: int, capsys) -> str:
    """`command + [root]` writes no context with `--no-context`, an n-frame one with `--context-frames n`
    (n: the longest episode), and nothing with `--context-frames n-1`; returns that run's stderr."""
    assert cli.main([*command, str(tmp_path / "a"), "--no-context"]) == 0
    assert schema.CONTEXT not in _info(tmp_path / "a")["features"]
    assert cli.main([*command, str(tmp_path / "b"), "--context-frames", str(n)]) == 0
    assert tuple(_info(tmp_path / "b")["features"][schema.CONTEXT]["shape"]) == (n * 26,)
    assert validate(tmp_path / "a").ok and validate(tmp_path / "b").ok
    capsys.readouterr()
    assert cli.main([*command, str(tmp_path / "c"), "--context-frames", str(n - 1)]) == 1
    assert not (tmp_path / "c").exists()
    return capsys.readouterr().err


def test_cli_subset_flags(tmp_path, episodes, capsys):
    src = write_episodes(tmp_path / "src", episodes, context_frames=None)
    common = ["subset", str(src), "--n", "4", "--seed", "0", "--root"]
    assert "19 frames, more than the 18" in _flags_do_what_they_say(common, tmp_path, 19, capsys)
    assert cli.main([*common, str(tmp_path / "d")]) == 0  # a new dataset: the default context
    assert tuple(_info(tmp_path / "d")["features"][schema.CONTEXT]["shape"]) == (W,)
    assert validate(tmp_path / "d").ok
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args([*common, "x", "--no-context", "--context-frames", "5"])
    with pytest.raises(DatasetInputError, match=re.escape("pass --context-frames")):
        subset(src, tmp_path / "e", n=4, context_frames=10)
    assert not (tmp_path / "e").exists()


def test_cli_convert_flags(tmp_path, capsys):
    eps = [truth(s, T=12 + s) for s in range(3)]
    write_csvs(tmp_path / "logs", eps)
    mp = write_mapping(tmp_path, tabular_mapping())
    base = ["convert", "--mapping", str(mp), "--input", str(tmp_path / "logs"), "--root"]
    err = _flags_do_what_they_say(base, tmp_path, 14, capsys)  # episodes of 12, 13, 14 frames
    assert "ep_002.csv: episode 2, row -, field 'observation.context': 14 frames, more than the 13" in err
    assert "pass --context-frames 14" in err and "1 problem(s)" in err


def test_record_flags_and_too_long_rollout(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rec_mod, "make_env", lambda name, render=False: FakeEnv())
    monkeypatch.setattr(rec_mod, "default_expert", lambda: fake_expert())
    base = ["record", "--env", "door_open", "--episodes", "3", "--no-progress", "--root"]
    # seeds 0, 1, 2 give 8, 9, 10 frames: the third rollout does not fit a 9-frame context
    err = _flags_do_what_they_say(base, tmp_path, 10, capsys)
    assert "episode 2, field 'observation.context': 10 frames, more than the 9" in err
    assert "start over with --overwrite --context-frames 10 (or larger), or --no-context" in err
    assert LeRobotDataset("l/p", root=tmp_path / "c.partial", video_backend="pyav").num_episodes == 2


def test_record_resume_keeps_the_partial_context(tmp_path, caplog):
    root = tmp_path / "ds"
    with pytest.raises(KeyboardInterrupt):
        record(
            "door_open",
            4,
            root,
            expert=fake_expert(interrupt_at=2),
            env=FakeEnv(),
            progress=False,
            context_frames=None,
        )
    record("door_open", 4, root, resume=True, expert=fake_expert(), env=FakeEnv(), progress=False)
    assert "resuming" in caplog.text and "context_frames=None (asked for 100)" in caplog.text
    assert schema.CONTEXT not in _info(root)["features"]
    with pytest.raises(RecordError, match=re.escape("--context-frames 0, expected >= 1")):
        record("door_open", 1, tmp_path / "x", expert=fake_expert(), env=FakeEnv(), context_frames=0)

"""The legacy per-frame episode copy `observation.context`: never written, still read (validated, summarised,
ignored by readers), stripped by `strip-context`; the former flags and command explain themselves."""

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
from dataset_tools.episode import as_episode
from dataset_tools.errors import DatasetInputError
from dataset_tools.info import format_summary, summarize
from dataset_tools.reader import data_files, load_context, load_frames, read_episodes
from dataset_tools.strip_context import strip_context
from dataset_tools.subset import subset
from dataset_tools.validate import validate
from dataset_tools.writer import EpisodeWriter, sidecar_row, write_episodes, write_sidecars

from .conftest import FakeEnv, fake_expert, make_episode

L = 20  # the legacy context of these datasets: 20 frames (episodes have 10 to 19)
W = L * schema.CONTEXT_CHANNELS


def legacy_dataset(root, episodes, context_frames: int = L):
    """A dataset as lerobot-seq2seq wrote them before the episode table: every frame carries its episode."""
    feats = {**schema.features(True), schema.CONTEXT: schema.context_feature(context_frames)}
    ds = LeRobotDataset.create(
        "local/old", 10, feats, root=root, use_videos=False, robot_type=schema.ROBOT_TYPE
    )
    rows = []
    for i, e in enumerate(episodes):
        ctx = schema.episode_context(e["states"], e["actions"], e["phases"], context_frames)
        for t in range(len(e["states"])):
            ds.add_frame(
                {
                    schema.OBS_STATE: e["states"][t],
                    schema.ACTION: e["actions"][t],
                    schema.PHASE: e["phases"][t : t + 1],
                    schema.HIDDEN_STATE: e["hidden_state"],
                    schema.CONTEXT: ctx,
                    "task": schema.DEFAULT_TASK,
                }
            )
        ds.save_episode()
        rows.append(sidecar_row(as_episode({**e, "source": f"old#{i}"}), i))
    ds.finalize()
    write_sidecars(root, rows, {"created_by": "record", "env": "door_open"})
    return root


@pytest.fixture
def old(tmp_path, episodes):
    return legacy_dataset(tmp_path / "old", episodes)


def _info(root):
    return json.loads((root / "meta" / "info.json").read_text())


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


def test_new_datasets_carry_no_copy(tmp_path, episodes):
    root = write_episodes(tmp_path / "ds", episodes)
    assert schema.CONTEXT not in _info(root)["features"]
    assert "context" not in format_summary(summarize(root))


@pytest.mark.slow
def test_a_legacy_dataset_validates_reads_and_summarises(old, episodes):
    assert validate(old).ok
    ctx = load_context(old, W)  # (N, W)
    assert ctx.shape == (sum(len(e["states"]) for e in episodes), W)
    np.testing.assert_array_equal(ctx[0], schema.episode_context(
        episodes[0]["states"], episodes[0]["actions"], episodes[0]["phases"], L))  # fmt: skip
    back = read_episodes(old)  # the column is not read
    np.testing.assert_array_equal(back[2].states, episodes[2]["states"])
    assert summarize(old)["context_frames"] == L
    assert (
        "legacy observation.context: L = 20 frames x 26 channels, not read by the policy"
        in format_summary(summarize(old))
    )


@pytest.mark.slow
def test_validate_catches_a_corrupted_frame(old, episodes):
    start = len(episodes[0]["states"]) + len(episodes[1]["states"])  # episode 2 starts here
    _set_context_value(old, start + 5, 3 * schema.CONTEXT_CHANNELS + 2, 123.0)  # row 3, channel 'fz'
    rep = validate(old)
    assert len(rep.problems) == 1, rep.problems
    p = rep.problems[0]
    assert (p.episode, p.row, p.field) == ("2", "5", schema.CONTEXT)
    assert p.message.startswith("context row 3 'fz' is 123, expected ")
    assert (
        "1 of 16 frame(s) differ" in p.message and "seq2seq-dataset strip-context SRC --root DST" in p.message
    )
    assert "      2     16       5    11     yes    yes 1 problem(s)" in rep.table()


@pytest.mark.slow
def test_validate_catches_a_corrupted_padding_row_and_valid_flag(old, episodes):
    T0 = len(episodes[0]["states"])
    _set_context_value(old, 0, (T0 - 1) * schema.CONTEXT_CHANNELS + schema.CONTEXT_VALID, 0.0)
    _set_context_value(old, T0 + 2, 19 * schema.CONTEXT_CHANNELS + 7, np.nan)  # a padding row of episode 1
    msgs = [(p.episode, p.row, p.message.split(":")[0]) for p in validate(old).problems]
    assert msgs == [
        ("0", "0", f"context row {T0 - 1} 'valid' is 0, expected 1"),
        ("1", "2", "context row 19 'y' is nan, expected 0"),
    ]


@pytest.mark.slow
def test_validate_wrong_context_shape(old):
    info_path = old / "meta" / "info.json"
    info = _info(old)
    info["features"][schema.CONTEXT]["shape"] = [W + 1]
    info_path.write_text(json.dumps(info))
    assert [str(p) for p in validate(old).problems] == [
        f"{info_path}: episode -, row -, field 'observation.context': float32 ({W + 1},), expected float32 "
        "(L * 26,) with L >= 1 frames"
    ]
    info["features"][schema.CONTEXT]["shape"] = [W]
    info["features"][schema.CONTEXT]["dtype"] = "float64"
    info_path.write_text(json.dumps(info))
    assert [p.message for p in validate(old).problems] == [f"float64 ({W},), expected float32 ({W},)"]
    info["features"][schema.CONTEXT] = schema.context_feature(10)  # a consistent-looking L the rows lack
    info_path.write_text(json.dumps(info))
    (p,) = validate(old).problems
    assert p.field == schema.CONTEXT and f"has {W} values, expected 260 numbers" in p.message


@pytest.mark.slow
def test_strip_context_copies_without_the_column(old, tmp_path, capsys):
    dst = tmp_path / "slim"
    assert cli.main(["strip-context", str(old), "--root", str(dst), "--no-progress"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {dst}"
    assert validate(dst).ok
    assert schema.CONTEXT not in _info(dst)["features"]
    a, b = load_frames(old, exclude=(schema.CONTEXT,)), load_frames(dst)
    assert list(a.columns) == list(b.columns)
    for k in a.columns:
        np.testing.assert_array_equal(np.stack(a[k].to_numpy()), np.stack(b[k].to_numpy()), err_msg=k)
    assert (dst / schema.EPISODES_SIDECAR).read_text() == (old / schema.EPISODES_SIDECAR).read_text()
    si = json.loads((old / schema.DATASET_SIDECAR).read_text())
    di = json.loads((dst / schema.DATASET_SIDECAR).read_text())
    assert di.pop("strip_context") == {"source": str(old), "source_context_frames": L}
    assert di == {**si, "repo_id": "local/slim"}  # the source's, and the copy's repo id
    sizes = [sum(f.stat().st_size for f in r.rglob("*") if f.is_file()) for r in (old, dst)]
    assert sizes[1] < sizes[0] / 3
    assert (
        cli.main(["strip-context", str(old), "--out", str(dst)]) == 1
    )  # exists (--out: the old name of --root)
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    with pytest.raises(DatasetInputError, match=re.escape("--out is the source itself")):
        strip_context(dst, dst, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old", "slim"]  # no temporary folder left


@pytest.mark.slow
def test_subset_of_a_legacy_dataset_has_no_copy(old, tmp_path):
    out = subset(old, tmp_path / "sub", 2, seed=0)
    assert schema.CONTEXT not in _info(out)["features"] and validate(out).ok


@pytest.mark.slow
def test_appending_to_a_legacy_dataset_is_refused(old, episodes):
    with pytest.raises(
        DatasetInputError, match=re.escape("copy it without the column first (`seq2seq-dataset")
    ):
        EpisodeWriter(old)


def test_removed_flags_and_command_explain_themselves(tmp_path, episodes, capsys, monkeypatch):
    src = write_episodes(tmp_path / "src", episodes)
    with pytest.raises(SystemExit) as e:
        cli.main(["subset", str(src), "--n", "2", "--root", str(tmp_path / "a"), "--context-frames", "30"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert (
        "--context-frames was removed: datasets carry no per-frame episode copy" in err
        and "Drop the flag" in err
    )
    assert not (tmp_path / "a").exists()
    assert cli.main(["subset", str(src), "--n", "2", "--root", str(tmp_path / "b"), "--no-context"]) == 0
    assert "note: --no-context is deprecated and will be removed" in capsys.readouterr().err
    assert schema.CONTEXT not in _info(tmp_path / "b")["features"]
    monkeypatch.setattr(rec_mod, "make_env", lambda name, render=False, randomize="off": FakeEnv())
    monkeypatch.setattr(rec_mod, "default_expert", lambda: fake_expert())
    rec = ["record", "--env", "door_open", "--episodes", "2", "--no-progress", "--root", str(tmp_path / "r")]
    assert cli.main([*rec, "--no-context"]) == 0
    assert schema.CONTEXT not in _info(tmp_path / "r")["features"]
    assert cli.main(["add-context", str(src), "--out", str(tmp_path / "c")]) == 2
    assert "add-context was removed: datasets carry no per-frame episode copy" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_a_kept_rollout_of_any_length_is_recorded(tmp_path):
    """No context to fit in any more: a 150-frame episode (longer than the old default L = 100) is kept."""
    rng = np.random.default_rng(0)

    def long_expert(env, seed):
        ep = make_episode(rng, T=150, k=40, seed=seed)
        return type("Rec", (), {**ep, "success": True})()

    root = rec_mod.record("door_open", 1, tmp_path / "ds", expert=long_expert, env=FakeEnv(), progress=False)
    assert LeRobotDataset("l/x", root=root, video_backend="pyav").num_frames == 150

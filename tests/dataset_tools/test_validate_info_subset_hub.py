from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from dataset_tools import schema
from dataset_tools.cli import build_parser, main
from dataset_tools.errors import DatasetInputError
from dataset_tools.hub import FolderRemote, HubRemote, dataset_card, pull, push
from dataset_tools.info import summarize
from dataset_tools.reader import data_files, read_episodes
from dataset_tools.subset import subset
from dataset_tools.validate import validate
from dataset_tools.writer import write_episodes

from .conftest import make_episode


@pytest.fixture
def dataset(tmp_path):
    rng = np.random.default_rng(3)
    eps = [make_episode(rng, T=10 + i % 4, k=2 + i % 3, seed=100 + i, success=i % 5 != 4) for i in range(12)]
    return write_episodes(tmp_path / "ds", eps, repo_id="local/ds")


@pytest.mark.slow
def test_validate_ok_and_table(dataset, capsys):
    assert main(["validate", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "episode frames explore skill success hidden status" in out
    assert "12 episode(s), 138 frame(s): OK" in out


@pytest.mark.slow
def test_validate_lists_every_problem(dataset, capsys):
    f = data_files(dataset)[0]
    df = pd.read_parquet(f)
    st = np.stack(df[schema.OBS_STATE].to_numpy())
    st[5, 0] = np.inf  # episode 0, frame 5
    df[schema.OBS_STATE] = list(st)
    ph = df[schema.PHASE].to_numpy().copy()
    ep1 = np.flatnonzero(df["episode_index"].to_numpy() == 1)
    ph[ep1[-1]] = 0.0  # episode 1 ends in exploration again
    df[schema.PHASE] = ph
    ts = df["timestamp"].to_numpy().copy()
    ep2 = np.flatnonzero(df["episode_index"].to_numpy() == 2)
    ts[ep2[3]] = ts[ep2[2]]  # episode 2: timestamp does not increase at frame 3
    df["timestamp"] = ts
    df.to_parquet(f)
    rc = main(["validate", str(dataset)])
    err = capsys.readouterr().err
    assert rc == 1
    assert "5 problem(s):" in err
    assert f"{f}: episode 0, row 5, field 'observation.state': non-finite value inf" in err
    assert f"episode 1, row {len(ep1) - 1}, field 'observation.phase': skill before exploration" in err
    assert "episode 2, row 3, field 'timestamp'" in err and "expected strictly increasing" in err
    assert "episode 1, row -, field 'n_exploration': sidecar says 3, the data has 4" in err


def test_validate_schema_and_hidden_consistency(dataset, capsys):
    info_path = dataset / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["features"][schema.ACTION]["shape"] = [7]
    info_path.write_text(json.dumps(info))
    rep = validate(dataset)
    assert [str(p) for p in rep.problems] == [
        f"{info_path}: episode -, row -, field 'action': float32 (7,), expected float32 (6,)"
    ]
    info["features"][schema.ACTION]["shape"] = [6]
    info_path.write_text(json.dumps(info))
    side = dataset / schema.EPISODES_SIDECAR
    rows = [json.loads(x) for x in side.read_text().splitlines()]
    rows[3]["hidden_state"] = None
    side.write_text("".join(json.dumps(r) + "\n" for r in rows))
    rep = validate(dataset)
    assert any(
        "hidden-state labels present for some episodes and absent for others" in str(p) for p in rep.problems
    )


def test_validate_not_a_dataset(tmp_path, capsys):
    assert main(["validate", str(tmp_path)]) == 1
    assert "is not a LeRobot v3 dataset (expected meta/info.json)" in capsys.readouterr().err


@pytest.mark.slow
def test_info_and_plot(dataset, tmp_path, capsys):
    s = summarize(dataset)
    assert s["episodes"] == 12 and s["frames"] == 138
    assert s["success_rate"] == pytest.approx(10 / 12)
    assert s["exploration"]["min"] == 2 and s["exploration"]["max"] == 4
    lo, hi = s["hidden_state_ranges"]["obj_x"]
    assert -0.1 <= lo <= hi <= 0.1
    png = tmp_path / "p" / "info.png"
    assert main(["info", str(dataset), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "success rate 83.3 %" in out and "exploration  min     2" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_subset_is_deterministic(dataset, tmp_path):
    a = subset(dataset, tmp_path / "a", 5, seed=7)
    b = subset(dataset, tmp_path / "b", 5, seed=7)
    c = subset(dataset, tmp_path / "c", 5, seed=8)
    sa, sb, sc = (read_episodes(x) for x in (a, b, c))
    seeds = [e.seed for e in sa]
    assert seeds == [e.seed for e in sb] and seeds != [e.seed for e in sc]
    assert all(e.success for e in sa)  # only demonstrations that succeeded
    src = {e.seed: e for e in read_episodes(dataset)}
    for e in sa:
        np.testing.assert_array_equal(e.states, src[e.seed].states)
    assert validate(a).ok
    big = read_episodes(subset(dataset, tmp_path / "big", 8, seed=7))
    assert set(seeds) <= {e.seed for e in big}  # nested for one seed: 5 of the 8
    with pytest.raises(DatasetInputError, match=re.escape("asked for 11 episodes,")):
        subset(dataset, tmp_path / "d", 11)
    assert not (tmp_path / "d").exists()
    assert main(["subset", str(dataset), "--n", "12", "--include-failed", "--root", str(tmp_path / "e")]) == 0


@pytest.mark.slow
def test_subset_first_keeps_the_first_n_in_recording_order(dataset, tmp_path):
    """A DAgger dataset as it stood after N demonstrations: its first N successful episodes, in order."""
    src = read_episodes(dataset)
    ok = [e.seed for e in src if e.success]
    out = tmp_path / "first"
    assert main(["subset", str(dataset), "--n", "4", "--first", "--root", str(out)]) == 0
    got = read_episodes(out)
    assert [e.seed for e in got] == ok[:4]
    for e, s in zip(got, (e for e in src if e.success), strict=False):
        np.testing.assert_array_equal(e.states, s.states)
    assert validate(out).ok
    info = json.loads((out / schema.DATASET_SIDECAR).read_text())
    assert info["first"] is True and info["seed"] is None
    assert [e.seed for e in read_episodes(subset(dataset, tmp_path / "f6", 6, first=True))] == ok[:6]


@pytest.mark.slow
def test_push_pull_local_remote(dataset, tmp_path):
    remote = tmp_path / "remote"
    assert main(["push", str(dataset), "--repo-id", "me/door", "--remote-dir", str(remote)]) == 0
    assert (remote / "me" / "door" / "meta" / "info.json").is_file()
    assert (remote / "me" / "door" / "README.md").read_text() == dataset_card(dataset, "me/door")
    assert not (dataset / "README.md").exists()  # the card goes to the remote, the dataset is untouched
    assert main(["pull", "me/door", "--root", str(tmp_path / "back"), "--remote-dir", str(remote)]) == 0
    np.testing.assert_array_equal(
        read_episodes(tmp_path / "back")[3].states, read_episodes(dataset)[3].states
    )
    assert main(["pull", "me/door", "--root", str(tmp_path / "back"), "--remote-dir", str(remote)]) == 1
    assert main(["pull", "me/nothing", "--root", str(tmp_path / "none"), "--remote-dir", str(remote)]) == 1
    assert not (tmp_path / "none").exists()


def test_push_refuses_invalid_and_pull_validates(dataset, tmp_path):
    (dataset / "meta" / "info.json").unlink()
    with pytest.raises(DatasetInputError, match="does not validate"):
        push(dataset, "me/bad", FolderRemote(tmp_path / "r"))
    bad_remote = tmp_path / "r2" / "me" / "bad"
    bad_remote.mkdir(parents=True)
    (bad_remote / "junk.txt").write_text("x")
    with pytest.raises(DatasetInputError, match="pulled me/bad does not validate"):
        pull("me/bad", tmp_path / "got", FolderRemote(tmp_path / "r2"))
    assert not (tmp_path / "got").exists()


@pytest.mark.slow
def test_hub_remote_calls_huggingface_hub(dataset, tmp_path):
    """HubRemote with injected HfApi / snapshot_download: the calls, with no network."""
    calls = []

    class FakeApi:
        def __init__(self, endpoint=None, token=None):
            calls.append(("init", endpoint, token))

        def __getattr__(self, name):
            return lambda *a, **k: calls.append((name, a, k))

    def fake_snapshot(repo_id, **kw):
        calls.append(("snapshot_download", repo_id, kw))
        import shutil

        shutil.copytree(dataset, kw["local_dir"])

    hub = HubRemote(
        endpoint="http://localhost:1", token="t", api_factory=FakeApi, snapshot_download=fake_snapshot
    )
    assert push(dataset, "me/door", hub) == "http://localhost:1/datasets/me/door"
    names = [c[0] for c in calls]
    assert names == ["init", "create_repo", "upload_folder", "upload_file", "delete_tag", "create_tag"]
    assert calls[2][2]["folder_path"] == str(dataset) and calls[2][2]["repo_type"] == "dataset"
    card = calls[3][2]
    assert card["path_in_repo"] == "README.md" and card["repo_type"] == "dataset"
    assert card["path_or_fileobj"].decode() == dataset_card(dataset, "me/door")
    assert calls[5][2]["tag"] == "v3.0"
    pull("me/door", tmp_path / "back", hub, revision="v3.0")
    assert calls[-1][0] == "snapshot_download" and calls[-1][2]["revision"] == "v3.0"
    assert calls[-1][2]["endpoint"] == "http://localhost:1"


@pytest.mark.parametrize(
    "cmd", ["record", "convert", "validate", "info", "subset", "strip-context", "push", "pull"]
)
def test_help_on_each_subcommand(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([cmd, "--help"])
    assert e.value.code == 0
    assert f"usage: seq2seq-dataset {cmd}" in capsys.readouterr().out


def test_dataset_card_is_lerobots_with_our_schema(dataset):
    """LeRobot's card (tags, robotics category, data files config, info.json) plus the schema summary."""
    import yaml

    card = dataset_card(dataset, "me/door")
    head, body = card.split("---\n")[1], card.split("---\n", 2)[2]
    meta = yaml.safe_load(head)
    assert meta["tags"][0] == "LeRobot" and "force-torque" in meta["tags"] and "franka_panda" in meta["tags"]
    assert meta["task_categories"] == ["robotics"]
    assert meta["configs"] == [{"config_name": "default", "data_files": "data/*/*.parquet"}]
    assert "This dataset was created using [LeRobot]" in body and '"codebase_version": "v3.0"' in body
    assert "**12 episodes, 138 frames at 10 fps; tasks: open the door; expert success rate 83.3 %.**" in body
    assert "| observation.state | (18,) |" in body and "fx (N)" in body and "wz (rad/s)" in body
    assert "drz (rad)" in body and "obj_yaw (rad)" in body and "0 = exploration, 1 = skill" in body
    assert "| exploration (phase 0) | 2 | 3.0 | 4 |" in body
    assert "meta/seq2seq_episodes.jsonl" in body

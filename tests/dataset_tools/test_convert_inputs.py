"""Nothing skipped silently: every input that gives no episode is listed with the reason and refused unless
`--skip-bad-inputs` (issue 27, point 5)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.convert.bags import write_bag
from dataset_tools.errors import DatasetInputError
from dataset_tools.reader import read_episodes

from . import multirate as mr
from .test_convert import tabular_mapping, truth, write_csvs, write_mapping


def _three_bags_one_without_metadata(tmp_path):
    for i in range(3):
        write_bag(tmp_path / "bags" / f"ep{i}", mr.bag_topics(mr.recording(seed=i, duration=2.0)))
    (tmp_path / "bags" / "ep1" / "metadata.yaml").unlink()  # an interrupted `ros2 bag record`
    return write_mapping(tmp_path, mr.bag_mapping())


@pytest.mark.slow
def test_a_ros2_bag_without_metadata_is_refused_with_the_fix(tmp_path, capsys):
    mp = _three_bags_one_without_metadata(tmp_path)
    rc = main(["convert", "--mapping", str(mp), "--input", str(tmp_path / "bags"), "--root",
               str(tmp_path / "out")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1 and not (tmp_path / "out").exists()  # was: exit 0, 2 episodes
    bag = tmp_path / "bags" / "ep1"
    assert (
        f"{bag}: episode -, row -, field '-': ROS 2 bag folder without metadata.yaml (what an interrupted "
        "`ros2 bag record` leaves), expected one: rosbags cannot read the storage file without it; rebuild "
        f"it with `ros2 bag reindex {bag}`; or convert the rest without this input (--skip-bad-inputs)"
    ) in err
    # given on its own, the same reason (not "file not found")
    with pytest.raises(DatasetInputError, match=re.escape(f"rebuild it with `ros2 bag reindex {bag}`")):
        convert([bag], mp, tmp_path / "out")


@pytest.mark.slow
def test_skip_bad_inputs_converts_the_rest_and_says_what_it_skipped(tmp_path, capsys):
    mp = _three_bags_one_without_metadata(tmp_path)
    assert main(["convert", "--mapping", str(mp), "--input", str(tmp_path / "bags"), "--root",
                 str(tmp_path / "out"), "--skip-bad-inputs"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    bag = tmp_path / "bags" / "ep1"
    assert (
        f"warning: skipped {bag}: episode -, row -, field '-': ROS 2 bag folder without metadata.yaml" in err
    )
    assert [e.source for e in read_episodes(tmp_path / "out")] == [
        str(tmp_path / "bags" / n) for n in ("ep0", "ep2")
    ]
    info = json.loads((tmp_path / "out" / "meta" / "seq2seq_info.json").read_text())
    assert len(info["skipped_inputs"]) == 1 and info["skipped_inputs"][0].startswith(
        f"{bag}: ROS 2 bag folder"
    )


def test_every_entry_of_a_folder_that_is_no_episode_is_listed(tmp_path, capsys):
    eps = [truth(s) for s in range(2)]
    logs = tmp_path / "logs"
    write_csvs(logs, eps)
    (logs / "ep_002.tsv").write_text("t\tfx\n0\t1\n")
    (logs / "old").mkdir()
    (logs / "README.md").write_text("recorded on the UR5\n")
    (logs / ".DS_Store").write_bytes(b"\0")
    np.savez(logs / "broken.npz", x=np.zeros(3))
    (logs / "broken.npz").write_bytes((logs / "broken.npz").read_bytes()[:40])  # truncated
    mp = write_mapping(tmp_path, tabular_mapping())
    rc = main(["convert", "--mapping", str(mp), "--input", str(logs), "--root", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 1 and not (tmp_path / "out").exists()
    assert "3 problem(s)" in err
    assert (
        f"{logs / 'ep_002.tsv'}: episode -, row -, field '-': not an episode input: extension '.tsv', "
        "expected one of" in err
    )
    assert (
        f"{logs / 'old'}: episode -, row -, field '-': not an episode input: a folder that is neither" in err
    )
    assert f"{logs / 'broken.npz'}: episode -, row -, field '-': cannot read npz archive" in err
    assert err.count("(--skip-bad-inputs)") == 3
    assert (
        f"note: not converted: {logs / 'README.md'} (a text or configuration file)" in err
    )  # said, not refused
    assert ".DS_Store" not in err
    assert main(["convert", "--mapping", str(mp), "--input", str(logs), "--root", str(tmp_path / "out"),
                 "--skip-bad-inputs"]) == 0  # fmt: skip
    assert len(read_episodes(tmp_path / "out")) == 2
    assert capsys.readouterr().err.count("warning: skipped ") == 3

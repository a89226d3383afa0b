"""ROS 1 / ROS 2 bags as inputs of `convert`, written here with rosbags' own writers (no bag is committed)."""

from __future__ import annotations

import logging
from contextlib import contextmanager

import numpy as np
import pytest

from dataset_tools.cli import main
from dataset_tools.convert import convert
from dataset_tools.convert.bags import TopicData, write_bag
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate

from . import multirate as mr
from .test_convert import write_mapping
from .test_convert_streams import check_against_truth


@contextmanager
def receive_time_warning(caplog, topic: str):
    """The one-line warning that `topic` is timed by the bag's receive times (logged, once per topic)."""
    log = logging.getLogger("dataset_tools")
    log.addHandler(caplog.handler)  # directly: the command line stops its propagation to the root
    try:
        with caplog.at_level(logging.WARNING, logger="dataset_tools"):
            yield
    finally:
        log.removeHandler(caplog.handler)
    msgs = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any(m.startswith(f"topic '{topic}' is timed by the bag's receive times") for m in msgs), msgs


@pytest.mark.parametrize("storage", ["sqlite3", "mcap", "ros1"])
@pytest.mark.slow
def test_one_bag_per_episode(tmp_path, storage, caplog):
    recs = [mr.recording(seed=s, duration=2.5 + s) for s in range(2)]
    (tmp_path / "bags").mkdir()
    for i, r in enumerate(recs):
        write_bag(
            tmp_path / "bags" / (f"ep{i}.bag" if storage == "ros1" else f"ep{i}"), mr.bag_topics(r), storage
        )
    mp = write_mapping(tmp_path, mr.bag_mapping())
    with receive_time_warning(caplog, "/phase"):
        convert([tmp_path / "bags"], mp, tmp_path / "out")
    assert validate(tmp_path / "out").ok
    eps = read_episodes(tmp_path / "out")
    for ep, r in zip(eps, recs, strict=True):
        check_against_truth(ep, r, 10, vel_atol=2e-6)
    assert eps[0].source.endswith("ep0.bag" if storage == "ros1" else "ep0")


@pytest.mark.slow
def test_tf_pose_derived_velocity_and_int_marker(tmp_path, caplog):
    """Pose from /tf (world -> tool0, among other transforms), velocity by finite differences, the
    boundary from an Int32 marker topic, the commanded pose on a TransformStamped-free PoseStamped."""
    r = mr.recording(seed=5)
    topics = mr.bag_topics(r)
    pose = np.concatenate([r.pos, r.quat], 1)
    topics["/tf"] = TopicData("tf", r.pose_t, pose, frames=("world", "tool0"))
    topics["/tf_other"] = TopicData("tf", r.pose_t, pose + 1.0, frames=("world", "camera"))
    topics["/phase_id"] = TopicData("int32", np.array([r.t0 + 0.5, r.t_boundary]), np.array([[0], [1]]))
    del topics["/ee_pose"], topics["/ee_twist"], topics["/phase"]
    write_bag(tmp_path / "bag", topics, "mcap")
    m = mr.bag_mapping(
        position="/tf[world->tool0].transform.translation",
        orientation={"quaternion": "/tf[world->tool0].transform.rotation"},
        velocity="derive",
        boundary={"topic": "/phase_id", "value": 1},
    )
    with receive_time_warning(caplog, "/phase_id"):
        convert([tmp_path / "bag"], write_mapping(tmp_path, m), tmp_path / "out")
    (ep,) = read_episodes(tmp_path / "out")
    check_against_truth(ep, r, 10, vel_atol=1e-4)


@pytest.mark.slow
def test_one_bag_cut_into_episodes_by_a_marker_topic(tmp_path, caplog):
    recs = [mr.recording(seed=s, t0=1_700_000_000.0 + 10 * s, duration=3.0) for s in range(3)]
    topics: dict[str, TopicData] = {}
    for name, d in mr.bag_topics(recs[0]).items():  # every topic: the three recordings one after the other
        parts = [mr.bag_topics(r)[name] for r in recs]
        values = None if d.values is None else np.concatenate([p.values for p in parts])
        topics[name] = TopicData(
            d.kind, np.concatenate([p.times for p in parts]), values, sum((p.text for p in parts), ())
        )
    starts = [r.t0 - 0.0005 for r in recs] + [recs[-1].t0 + 3.5]
    topics["/episode"] = TopicData("string", np.array(starts), text=("start", "start", "start", "stop"))
    write_bag(tmp_path / "session", topics, "sqlite3")
    m = mr.bag_mapping(split={"topic": "/episode", "stop_value": "stop"})
    with receive_time_warning(caplog, "/phase"):
        convert([tmp_path / "session"], write_mapping(tmp_path, m), tmp_path / "out")
    eps = read_episodes(tmp_path / "out")
    assert [e.source for e in eps] == [f"{tmp_path / 'session'}#session_{i}" for i in range(3)]
    for ep, r in zip(eps, recs, strict=True):
        check_against_truth(ep, r, 10, vel_atol=2e-6)


def _fails(tmp_path, capsys, m, names) -> str:
    out = tmp_path / "out"
    argv = ["convert", "--mapping", str(write_mapping(tmp_path, m)), "--input"]
    rc = main([*argv, *(str(tmp_path / n) for n in names), "--root", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and not out.exists(), err
    return err


@pytest.mark.slow
def test_bag_problems_listed_at_once(tmp_path, capsys):
    r = mr.recording(seed=0, duration=2.0)
    no_twist = mr.bag_topics(r)
    del no_twist["/ee_twist"]
    write_bag(tmp_path / "a_no_twist", no_twist)
    write_bag(tmp_path / "b_no_marker", mr.bag_topics(r, marker="explore"))
    write_bag(tmp_path / "c_ok", mr.bag_topics(r))
    err = _fails(tmp_path, capsys, mr.bag_mapping(), ["a_no_twist", "b_no_marker", "c_ok"])
    a, b = tmp_path / "a_no_twist", tmp_path / "b_no_marker"
    assert "2 problem(s)" in err
    assert (
        f"{a}: episode a_no_twist, row -, field 'velocity': no topic '/ee_twist' in the bag; topics: [" in err
    )
    assert (
        f"{b}: episode b_no_marker, row -, field 'observation.phase': no boundary marker on '/phase' with "
        "data "
        "'skill' in this episode (data seen: ['explore'])" in err
    )
    err = _fails(
        tmp_path, capsys, mr.bag_mapping(wrench="/ft.wrench.forse", velocity=["/ee_twist.header"]), ["c_ok"]
    )
    c = tmp_path / "c_ok"
    assert (
        f"{c}: episode c_ok, row -, field 'wrench': no field 'wrench.forse' in '/ft' messages; fields: ["
        in err
    )
    assert f"{c}: episode c_ok, row -, field 'velocity': '/ee_twist.header.frame_id' is text ('world')" in err


def _example():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "sim_to_bag.py"
    spec = importlib.util.spec_from_file_location("sim_to_bag", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_worked_example_bags_convert_back_to_the_env_own_recording(tmp_path, caplog):
    """examples/sim_to_bag.py: the sim's 500/100/10 Hz logs, converted back to 10 Hz, are the env's own
    10 Hz recording of the same episode (with the filter off; with it, all but the wrench)."""
    import yaml

    ex = _example()
    (rec,) = ex.record_bags(tmp_path / "bags", 1, seed=0)
    mapping = yaml.safe_load((tmp_path / "bags" / "mapping.yaml").read_text())
    for name, streams in (("filtered", {}), ("raw", {ex.TOPICS["wrench"]: {"lowpass_hz": 0}})):
        mp = write_mapping(tmp_path, {**mapping, "streams": streams}, f"{name}.yaml")
        with receive_time_warning(caplog, "/task_phase"):
            convert([tmp_path / "bags"], mp, tmp_path / name)
        (ep,) = read_episodes(tmp_path / name)
        np.testing.assert_allclose(ep.states[:, 6:], rec.states[:, 6:], atol=1e-6)
        np.testing.assert_allclose(ep.actions, rec.actions, atol=1e-6)
        np.testing.assert_array_equal(ep.phases, rec.phases)
        err = np.abs(ep.states[:, :6] - rec.states[:, :6]).max()
        assert err < 1e-4 if name == "raw" else err > 0.1  # the 2.5 Hz low-pass visibly smooths contacts

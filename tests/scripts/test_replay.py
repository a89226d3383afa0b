"""seq2seq-replay: saved .rrd files read back with rerun's own reader (rerun.experimental.RrdReader).

Fixtures: a 4-episode door-open dataset recorded with the sim experts (with and without the hidden-state
label) and two small untrained Seq2Seq policies built on it (Oracle and plain), saved the LeRobot way.
"""

from __future__ import annotations

import shutil
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rerun")

import gymnasium as gym
from rerun.experimental import RrdReader

import lerobot_policy_seq2seq  # noqa: F401  registers the policy types
import sim_envs
from dataset_tools import schema
from dataset_tools.episode import Episode
from dataset_tools.reader import read_episodes
from dataset_tools.writer import write_episodes
from lerobot_seq2seq.scripts import replay
from sim_envs.experts import run_expert_episode

N_EPISODES = 4
PER_FRAME = (
    "/wrench/force", "/wrench/torque", "/ee/position", "/ee/rotation", "/ee/velocity/linear",
    "/ee/velocity/angular", "/action", "/phase", "/world/ee", "/world/ee_path", "/world/wrench/force",
)  # fmt: skip


@pytest.fixture(scope="module")
def door_roots(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    env = gym.make(sim_envs.DOOR_OPEN_ID)
    records = [run_expert_episode(env, seed) for seed in range(N_EPISODES)]
    env.close()
    base = tmp_path_factory.mktemp("replay")
    labelled = write_episodes(base / "door", records)
    unlabelled = write_episodes(
        base / "door_nolabel",
        [Episode(states=r.states, actions=r.actions, phases=r.phases, hidden_state=None) for r in records],
    )
    return {"labelled": Path(labelled), "unlabelled": Path(unlabelled)}


def save_policy(root: Path, out: Path, oracle_weight: float) -> Path:
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_seq2seq import Seq2SeqConfig

    meta = LeRobotDatasetMetadata("local/door", root=root)
    cfg = Seq2SeqConfig(
        device="cpu", dim_model=32, n_heads=2, dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1,
        oracle_weight=oracle_weight,
    )  # fmt: skip
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    return out


@pytest.fixture(scope="module")
def policies(door_roots: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("policies")
    return {
        "oracle": save_policy(door_roots["labelled"], base / "oracle", oracle_weight=1.0),
        "plain": save_policy(door_roots["labelled"], base / "plain", oracle_weight=0.0),
    }


class Rrd:
    """What a saved recording holds, read with rerun's reader: per entity, the temporal rows and values."""

    def __init__(self, path: Path) -> None:
        reader = RrdReader(path)
        self.n_blueprints = len(reader.blueprints())
        self.rows: dict[str, int] = defaultdict(int)
        self.static: set[str] = set()
        self.columns: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
        for chunk in reader.store().stream():
            path_ = chunk.entity_path
            if path_.startswith("/__"):
                continue
            batch = chunk.to_record_batch()
            if chunk.is_static:
                self.static.add(path_)
            else:
                self.rows[path_] += chunk.num_rows
            for name in batch.schema.names:
                self.columns[path_][name] += batch.column(name).to_pylist()

    @property
    def entities(self) -> set[str]:
        return set(self.rows) | self.static

    def scalars(self, entity: str) -> np.ndarray:
        """(rows, k) values of a Scalars entity, in frame order."""
        col = self.columns[entity]
        order = np.argsort(col["frame_index"])
        return np.asarray(col["Scalars:scalars"], dtype=np.float64)[order]

    def text(self, entity: str) -> str:
        return " ".join(t for row in self.columns[entity]["TextDocument:text"] for t in row)


def run(argv: list[str], tmp_path: Path) -> tuple[Rrd, int]:
    out = tmp_path / "out.rrd"
    code = replay.main([*argv, "--save", str(out)])
    return Rrd(out), code


@pytest.mark.slow
def test_dataset_episode_has_entities_and_one_row_per_frame(door_roots, tmp_path, capsys) -> None:
    root = door_roots["labelled"]
    ep = read_episodes(root, [1])[0]
    T, T_e = len(ep), ep.n_exploration
    rrd, code = run(["--root", str(root), "--episode", "1"], tmp_path)
    assert code == 0
    assert rrd.n_blueprints == 1, "the default blueprint must be saved with the recording"
    for entity in PER_FRAME:
        assert rrd.rows[entity] == T, entity
    assert rrd.rows["/success"] == 1  # a recording knows its outcome only at the end
    # the scene is read from the task's compiled model (geoms named as in door_scene.xml), posed at e
    assert {"/world/scene/true/cabin", "/world/scene/true/cabin/carcass", "/world/scene/true/door/door_panel",
            "/status", "/latent/status"} <= rrd.static  # fmt: skip
    assert rrd.rows["/world/tool/panda_tool"] == T  # the tool follows the recorded EE pose
    assert "/world/tool/panda_tool/panda_probe" in rrd.static
    np.testing.assert_allclose(rrd.scalars("/wrench/force"), ep.states[:, :3], rtol=1e-6)
    np.testing.assert_array_equal(rrd.scalars("/phase")[:, 0], ep.phases)
    assert int(np.sum(rrd.scalars("/phase") == 0)) == T_e
    assert not {"/latent/error", "/latent/estimate", "/plan/planned", "/world/contacts"} & rrd.entities
    assert "latent error unavailable" in rrd.text("/latent/status")
    assert "latent error unavailable" in capsys.readouterr().out


@pytest.mark.slow
def test_unlabelled_episode_with_policy_says_latent_error_unavailable(
    door_roots, policies, tmp_path, capsys
) -> None:
    root = door_roots["unlabelled"]
    ep = read_episodes(root, [0])[0]
    rrd, code = run(
        ["--root", str(root), "--episode", "0", "--policy.path", str(policies["oracle"])], tmp_path
    )
    assert code == 0
    assert rrd.rows["/wrench/force"] == len(ep)
    assert rrd.rows["/latent/estimate"] == ep.n_exploration  # the belief is still shown
    assert rrd.rows["/world/scene/estimated/cabin"] == ep.n_exploration
    assert rrd.rows["/plan/planned"] >= 1
    assert not {"/latent/error", "/latent/true", "/world/scene/true/cabin"} & rrd.entities
    status = rrd.text("/latent/status")
    assert "latent error unavailable" in status and "no hidden-state label" in status
    assert "no hidden-state label" in capsys.readouterr().out


def test_live_rollout_logs_plan_contacts_and_latent_error(policies, tmp_path) -> None:
    argv = [
        "--policy.path",
        str(policies["oracle"]),
        "--env",
        "door_open",
        "--seed",
        "2",
        "--max-steps",
        "45",
    ]
    rrd, code = run(argv, tmp_path)
    assert code == 0
    T = rrd.rows["/wrench/force"]
    assert 0 < T <= 45
    for entity in (*PER_FRAME, "/success", "/task/hinge_angle", "/world/contacts", "/world/contacts/force"):
        assert rrd.rows[entity] == T, entity
    # a live rollout poses every scene body at every frame: the door swings with the hinge
    for entity in ("/world/scene/true/cabin", "/world/scene/true/door", "/world/tool/panda_tool"):
        assert rrd.rows[entity] == T, entity
    T_e = int(np.sum(rrd.scalars("/phase")[:, 0] == schema.PHASE_EXPLORATION))
    assert 0 < T_e < T
    for entity in (
        "/latent/z",
        "/latent/estimate",
        "/latent/true",
        "/latent/error",
        "/world/scene/estimated/cabin",
    ):
        assert rrd.rows[entity] == T_e, entity
    error = rrd.scalars("/latent/error")
    assert error.shape == (T_e, 2) and np.all(np.isfinite(error)) and np.all(error >= 0)
    # the estimate is un-standardised: near the cabin's range (x ~ 0.53 m), not near 0
    assert np.all(np.abs(rrd.scalars("/latent/estimate")[:, 0] - 0.53) < 1.0)
    n_plan = rrd.rows["/plan/planned"]
    assert 0 < n_plan <= T - T_e and rrd.rows["/plan/executed"] == n_plan
    assert rrd.rows["/world/plan/planned"] == 1
    assert "/camera/image" not in rrd.entities
    assert "latent error after the last exploration step" in rrd.text("/latent/status")


@pytest.mark.slow
def test_live_rollout_with_render_logs_camera_frames(policies, tmp_path) -> None:
    argv = ["--policy.path", str(policies["plain"]), "--seed", "0", "--max-steps", "3", "--render"]
    rrd, code = run(argv, tmp_path)
    assert code == 0
    assert rrd.rows["/camera/image"] == rrd.rows["/wrench/force"] == 3


def test_plain_seq2seq_latent_is_logged_but_not_compared(door_roots, policies, tmp_path) -> None:
    root = door_roots["labelled"]
    ep = read_episodes(root, [2])[0]
    rrd, code = run(
        ["--root", str(root), "--episode", "2", "--policy.path", str(policies["plain"])], tmp_path
    )
    assert code == 0
    assert rrd.rows["/latent/z"] == ep.n_exploration
    assert not {"/latent/error", "/latent/estimate", "/world/scene/estimated/cabin"} & rrd.entities
    assert "not meaningful" in rrd.text("/latent/status")


def test_missing_rerun_gives_install_hint(door_roots, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` now raises ImportError
    code = replay.main(["--root", str(door_roots["labelled"]), "--save", str(tmp_path / "x.rrd")])
    assert code == 1
    assert "pip install 'rerun-sdk" in capsys.readouterr().err
    assert not (tmp_path / "x.rrd").exists()


def test_bad_arguments(door_roots, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        replay.main(["--save", str(tmp_path / "x.rrd")])
    assert exc.value.code == 2
    argv = ["--root", str(door_roots["labelled"]), "--episode", "99", "--save", str(tmp_path / "x.rrd")]
    assert replay.main(argv) == 1
    assert f"--episode=99 is out of range: {door_roots['labelled']} has episodes 0..{N_EPISODES - 1}" in (
        capsys.readouterr().err
    )
    missing = tmp_path / "nothing"
    shutil.rmtree(missing, ignore_errors=True)
    assert replay.main(["--policy.path", str(missing), "--save", str(tmp_path / "x.rrd")]) == 1
    assert "has no config.json" in capsys.readouterr().err


def test_snap_on_episode_draws_rail_socket_and_latch(tmp_path) -> None:
    """The same replay on the other task: geometry from its model (rail, socket, latch mesh), no door code."""
    spec = sim_envs.get_task("snap_on")
    env = spec.make_env()
    rec = run_expert_episode(env, 0)
    env.close()
    root = write_episodes(tmp_path / "snap", [rec], task=spec.task)
    rrd, code = run(["--root", str(root), "--episode", "0"], tmp_path)
    assert code == 0
    T = len(rec)
    assert {
        "/world/scene/true/rail",
        "/world/scene/true/rail/rail_lip_far",
        "/world/scene/true/rail/neighbour",
        "/world/tool/panda_tool/panda_socket",
        "/world/tool/panda_latch/panda_latch_tooth",
    } <= rrd.static
    assert rrd.rows["/world/tool/panda_tool"] == rrd.rows["/world/tool/panda_latch"] == T
    assert not any("cabin" in e or "door" in e for e in rrd.entities)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is X11 / Wayland's")
def test_without_a_display_the_recording_is_saved_instead_of_spawning_a_viewer(monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    args = replay.parse_args(["--root", "data/door_open", "--episode", "3"])
    assert args.save == str(Path("outputs") / "replay" / "door_open_ep3.rrd")
    assert "no display" in capsys.readouterr().err
    args = replay.parse_args(["--policy.path", "ckpt", "--env", "snap_on", "--seed", "7"])
    assert args.save == str(Path("outputs") / "replay" / "snap_on_seed7.rrd")
    assert replay.parse_args(["--root", "d", "--save", "x.rrd"]).save == "x.rrd"  # a choice is kept
    for flag in ("--device", "--policy.device"):  # --device as in the other commands; the old name kept
        assert replay.parse_args(["--root", "d", flag, "cuda", "--save", "x.rrd"]).policy_device == "cuda"
    with pytest.raises(SystemExit):
        replay.parse_args(["--root", "d", "--spawn"])
    assert "--spawn needs a display" in capsys.readouterr().err
    monkeypatch.setenv("DISPLAY", ":0")
    assert replay.parse_args(["--root", "d"]).save is None  # a display: the viewer spawns

"""lerobot-policy-server (LeRobot 0.7) serves a Seq2Seq checkpoint: started through its own entry point on the
loopback address with the settings lerobot_seq2seq.serving writes, it runs door episodes for a client in
this (another) process with the actions in-process inference gives, episode after episode (the server's
`reset`), refuses malformed observations with an error to the client and goes on serving."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lerobot.remote_inference import ErrorCode, ProtocolError

from dataset_tools import schema
from lerobot_seq2seq.harness.checkpoints import LeRobotPolicy
from lerobot_seq2seq.harness.rollout import BatchPolicy, eval_seeds, make_vector_env, run_episodes
from lerobot_seq2seq.scripts import serve
from lerobot_seq2seq.serving import (
    DEFAULT_HOST,
    RemotePolicy,
    endpoint,
    server_config,
)

LEROBOT_POLICY_SERVER = shutil.which("lerobot-policy-server") or str(
    Path(sys.executable).parent / "lerobot-policy-server"
)
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
READY = "Policy server ready"
START_TIMEOUT_S = 90


class Recorder:
    """A BatchPolicy that keeps the actions of `policy`, episode by episode."""

    def __init__(self, policy: BatchPolicy) -> None:
        self.policy = policy
        self.episodes: list[list[np.ndarray]] = []

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        self.policy.reset(seeds, obs, infos)
        self.episodes.append([])

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        action = self.policy.act(obs, infos)
        self.episodes[-1].append(np.array(action[0]))
        return action


def free_port() -> int:
    with socket.socket() as s:
        s.bind((DEFAULT_HOST, 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def served(seq2seq_ckpt: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """lerobot-policy-server serving `seq2seq_ckpt` for door_open on a free loopback port, until the module's
    tests end (stopped by SIGTERM, killed if it does not stop); yields its endpoint."""
    tmp_path = tmp_path_factory.mktemp("server")
    port = free_port()
    config = tmp_path / "serve.json"
    assert serve.main([str(seq2seq_ckpt), "--env", "door_open", "--port", str(port), "-o", str(config)]) == 0
    log = tmp_path / "server.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [LEROBOT_POLICY_SERVER, f"--config_path={config}"],
            cwd=tmp_path, env=ENV, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while READY not in log.read_text():
            assert proc.poll() is None, f"the server exited ({proc.returncode}):\n{log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, (
                f"no {READY!r} in {START_TIMEOUT_S} s:\n{log.read_text()[-3000:]}"
            )
            time.sleep(0.2)
        yield endpoint(port=port)
        assert proc.poll() is None, f"the server died:\n{log.read_text()[-3000:]}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)


@pytest.mark.slow
def test_policy_server_runs_door_episodes_as_in_process_inference(seq2seq_ckpt: Path, served: str) -> None:
    seeds = eval_seeds(0, 2)
    server = RemotePolicy(served, "door_open")
    remote = Recorder(server)
    try:
        vec = make_vector_env("door_open", 1)
        try:
            remote_results = run_episodes(remote, vec, seeds, progress=False)
        finally:
            vec.close()

        # Malformed observations: the server's error comes back, the session goes on.
        state = np.zeros(schema.STATE_DIM, dtype=np.float32)
        wrong: dict[str, dict[str, np.ndarray]] = {
            "wrong shape": {schema.OBS_STATE: np.zeros(schema.STATE_DIM - 1, dtype=np.float32)},
            "missing key": {},
            "wrong dtype": {schema.OBS_STATE: state.astype(np.float64)},
            "extra key": {schema.OBS_STATE: state, "observation.image": np.zeros(3, dtype=np.float32)},
        }
        for what, features in wrong.items():
            with pytest.raises(ProtocolError) as err:
                server.step(features)
            assert err.value.code is ErrorCode.INCOMPATIBLE, (what, err.value)
            assert re.search(
                "Invalid feature observation.state|Observation feature keys differ", str(err.value)
            )
        assert server.step({schema.OBS_STATE: state}).shape == (schema.ACTION_DIM,)
    finally:
        server.close()

    # In-process: the checkpoint as seq2seq-eval loads it, after the episode lerobot-policy-server's warm-up
    # starts on zero observations (lerobot.remote_inference.load_deployment), which draws an exploration.
    local = Recorder(LeRobotPolicy(seq2seq_ckpt, "door_open"))
    zeros = np.zeros((1, schema.STATE_DIM), dtype=np.float32)
    local.policy.reset([0], zeros, [{}])
    local.policy.act(zeros, [{}])
    vec = make_vector_env("door_open", 1)
    try:
        local_results = run_episodes(local, vec, seeds, progress=False)
    finally:
        vec.close()

    assert len(remote.episodes) == len(local.episodes) == 2
    for k, (got, expected) in enumerate(zip(remote.episodes, local.episodes, strict=True)):
        assert len(got) == len(expected), (k, len(got), len(expected))
        np.testing.assert_allclose(np.stack(got), np.stack(expected), atol=1e-6, err_msg=f"episode {k}")
    assert [r.steps for r in remote_results] == [r.steps for r in local_results]
    assert [r.success for r in remote_results] == [r.success for r in local_results]
    for actions in remote.episodes:  # each episode explored, then moved by the plan: not a constant action
        assert len({tuple(a) for a in actions}) > 2


@pytest.mark.slow
def test_policy_server_serves_only_its_checkpoint(served: str) -> None:
    with pytest.raises(ProtocolError, match="Expected artifact differs from deployed checkpoint"):
        RemotePolicy(served, "door_open", expected_artifact="sha256:" + "0" * 64)
    with RemotePolicy(served, "door_open") as remote:  # the server is still there for a client
        assert remote.artifact_identity.startswith("sha256:")


@pytest.fixture
def checkpoint_dir(tmp_path: Path) -> Path:
    """A folder with a config.json (server_config reads nothing else of it)."""
    (tmp_path / "config.json").write_text("{}")
    return tmp_path


def test_server_config_listens_on_the_loopback_address_unless_told(checkpoint_dir: Path) -> None:
    cfg = server_config(checkpoint_dir, "door_open")
    assert cfg["zenoh"]["listen_endpoints"] == ["tcp/127.0.0.1:7447"]
    assert cfg["model"]["repo_or_path"] == str(checkpoint_dir.resolve())
    assert [f["name"] for f in cfg["features"]] == [schema.OBS_STATE]
    assert tuple(cfg["features"][0]["names"]) == schema.STATE_NAMES
    assert tuple(cfg["action_feature"]["names"]) == schema.ACTION_NAMES
    other = server_config(checkpoint_dir, "door_open", host="0.0.0.0", port=9000)
    assert other["zenoh"]["listen_endpoints"] == ["tcp/0.0.0.0:9000"]


def test_server_config_refuses_what_is_no_checkpoint_or_task(tmp_path: Path, checkpoint_dir: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=re.escape(f"{empty} has no config.json, expected a LeRobot")):
        server_config(empty, "door_open")
    with pytest.raises(ValueError, match=re.escape("--env 'door' is not a task; expected one of door_")):
        server_config(checkpoint_dir, "door")
    with pytest.raises(ValueError, match=re.escape("port 0, expected 1..65535")):
        server_config(checkpoint_dir, "door_open", port=0)


def test_serve_config_command_writes_the_file_and_refuses_a_wrong_task(checkpoint_dir: Path, capsys) -> None:
    out = checkpoint_dir / "serve.json"
    assert serve.main([str(checkpoint_dir), "--env", "door_open", "-o", str(out)]) == 0
    assert json.loads(out.read_text()) == json.loads(json.dumps(server_config(checkpoint_dir, "door_open")))
    assert f"lerobot-policy-server --config_path={out}" in capsys.readouterr().out
    assert serve.main([str(checkpoint_dir), "--env", "door", "-o", str(out)]) == 1
    assert "seq2seq-serve-config: --env 'door' is not a task; expected one of" in capsys.readouterr().err

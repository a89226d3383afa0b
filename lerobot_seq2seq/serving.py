"""Serving a Seq2Seq checkpoint with LeRobot 0.7's policy server (`lerobot-policy-server`) and driving it.

LeRobot's server runs any registered policy type through its default chunk runner
(`lerobot.inference.PolicyRunner`), given three things this module and the policy provide:

- the policy's chunk contract, `Seq2SeqPolicy.chunk_inference_spec`: chunks of one action, each from the
  current observation, with the episode's state kept between calls and cleared by `reset()`. The server
  calls `reset()` when a session opens and on every `reset` control of its client, so each episode
  explores, plans once at the end of the exploration and executes the plan, as in-process;
- an explicit deployment (observation and action features, their semantics, the action rate, the
  endpoint): `server_config` writes it as the JSON that `lerobot-policy-server --config_path` reads. The
  features are those LeRobot's sim robot declares for the task (`--robot.type=sim --robot.env.type=<task>`,
  semantics `gym-delta-v1`); the server listens on the loopback address unless another host is given;
- a client: `RemotePolicy`, seq2seq-eval's `BatchPolicy` over LeRobot's `RemoteClient`, one observation
  sent, one action back, a `reset` control per episode.

What LeRobot's server does by itself: it serves only the checkpoint it was started with (clients cannot name
a model; it announces the checkpoint's content hash, `artifact_identity`, checks it on every request, and a
client may pin it with `expected_artifact`), and it checks every observation against the declared features
before the policy sees it: a missing or extra key, a wrong shape or dtype comes back to the client as an
error and the session goes on (LeRobot's codec refuses non-finite values already). It warms the policy up on
zero observations before it listens: that warm-up starts an episode, so it takes the first exploration the
checkpoint's bank generator draws (`bank_seed`); the served episodes then draw what a policy loaded
in-process draws after one such episode.

The step-by-step semantics need one request per executed action with the observation that action follows,
as `RemotePolicy` sends them. LeRobot's asynchronous client (`lerobot-rollout --inference.type=remote`)
requests ahead of playback (`refill_seconds`), which suits chunking policies, not this one (not tested).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Self
from uuid import uuid4

import numpy as np
from lerobot.envs.configs import EnvConfig
from lerobot.inference import (
    ChunkRequest,
    ExecutionMode,
    FeatureSpec,
    ObservationSnapshot,
    RemoteInferenceConfig,
)
from lerobot.policies.rtc import QueueSnapshot
from lerobot.remote_inference import RemoteClient
from lerobot.sim.config import SimConfig, SimSettings

import sim_envs.lerobot_envs  # noqa: F401  registers the EnvConfigs of the tasks
from dataset_tools import schema
from lerobot_seq2seq.harness.tasks import task_spec

DEFAULT_HOST = "127.0.0.1"  # the loopback address: another machine reaches the server only when told to
DEFAULT_PORT = 7447  # Zenoh's default port, also RemoteInferenceConfig's default endpoint


@dataclass(frozen=True)
class ServingContract:
    """What a server and its clients agree on for one task: the observation features (the policy's inputs),
    the action, their semantics, the action rate and the language task."""

    features: tuple[FeatureSpec, ...]
    action: FeatureSpec
    semantics: str
    fps: float
    task: str
    robot_type: str


def serving_contract(env_name: str) -> ServingContract:
    """The contract of task `env_name`, as LeRobot's sim robot describes the task (the same state and
    action names and semantics), restricted to the policy's input, `observation.state`."""
    spec = task_spec(env_name)  # a TaskError (ValueError) listing the tasks for another name
    settings = EnvConfig.get_choice_class(spec.name)().sim_settings()
    sim = SimConfig.resolve(SimSettings(**settings), settings["task"])
    state = FeatureSpec(
        schema.OBS_STATE, (schema.STATE_DIM,), "float32", names=sim.state_names, semantics=sim.semantics
    )
    action = FeatureSpec(
        schema.ACTION, (schema.ACTION_DIM,), "float32", names=sim.action_names, semantics=sim.semantics
    )
    return ServingContract((state,), action, sim.semantics, float(sim.fps), spec.task, sim.robot_type)


def endpoint(host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> str:
    """The Zenoh TCP endpoint of `host`:`port` (an IPv6 address in brackets)."""
    if not 0 < port < 65536:
        raise ValueError(f"port {port}, expected 1..65535")
    return f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}"


def server_config(
    checkpoint: str | Path,
    env_name: str,
    *,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    device: str = "cpu",
    deployment: str | None = None,
) -> dict[str, Any]:
    """The settings of `lerobot-policy-server` (its `ServerConfig`, as JSON for `--config_path`) serving
    `checkpoint` for task `env_name` on `host`:`port`. Every other setting keeps LeRobot's default and can
    be overridden on its command line."""
    path = Path(checkpoint)
    if not (path / "config.json").is_file():
        raise ValueError(
            f"{path} has no config.json, expected a LeRobot checkpoint folder "
            "(.../checkpoints/<step>/pretrained_model)"
        )
    contract = serving_contract(env_name)
    return {
        "deployment": deployment or default_deployment(env_name),
        "model": {"repo_or_path": str(path.resolve()), "device": device},
        "semantics": contract.semantics,
        "robot_type": contract.robot_type,
        "features": [asdict(f) for f in contract.features],
        "action_feature": asdict(contract.action),
        "execution": {"action_fps": contract.fps},
        "zenoh": {"listen_endpoints": [endpoint(host, port)]},
    }


def default_deployment(env_name: str) -> str:
    """The deployment name a server of task `env_name` announces unless told another: seq2seq-<task>."""
    return f"seq2seq-{env_name}"


def write_server_config(config: Mapping[str, Any], path: str | Path) -> Path:
    """Write `server_config`'s settings as JSON at `path`; returns the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(config, indent=2) + "\n")
    return out


class RemotePolicy:
    """seq2seq-eval's `BatchPolicy` served by `lerobot-policy-server`: one env (B = 1), one observation sent
    per step and the action it gets back; `reset` starts a new episode on the server (its `reset` control:
    the server calls the policy's `reset()`). Holds the server's only session until `close()`."""

    def __init__(
        self,
        server: str,
        env_name: str,
        *,
        deployment: str | None = None,
        expected_artifact: str | None = None,
        timeout_s: float = 10.0,
    ) -> None:
        self.contract = serving_contract(env_name)
        config = RemoteInferenceConfig(
            endpoint=server,
            deployment=deployment or default_deployment(env_name),
            expected_artifact=expected_artifact,
            semantics=self.contract.semantics,
            mode=ExecutionMode.CHUNK.value,
            chunk_merge="append",  # one action per request: nothing to align
            handshake_timeout_s=timeout_s,
            action_timeout_s=timeout_s,
        )
        self.client = RemoteClient.connect(config)
        try:
            self.client.admit(
                features=self.contract.features,
                action_feature=self.contract.action,
                semantics=self.contract.semantics,
                action_interval=1.0 / self.contract.fps,
                mode=ExecutionMode.CHUNK.value,
            )
        except BaseException:
            self.client.close()
            raise
        steps = self.client.capabilities.execution_steps
        if steps != 1:
            self.client.close()
            raise ValueError(
                f"the server returns chunks of {steps} actions, expected 1 (a Seq2Seq checkpoint served by "
                "lerobot-policy-server): is it serving another policy type?"
            )
        self.name = f"remote:{server}/{config.deployment}"

    @property
    def artifact_identity(self) -> str:
        """The content hash of the checkpoint the server serves."""
        return str(self.client.artifact_identity)

    def reset(self, seeds: Sequence[int], obs: np.ndarray, infos: list[dict[str, Any]]) -> None:
        if obs.shape[0] != 1:
            raise ValueError(f"RemotePolicy drives one env, got {obs.shape[0]}: run it with --n-envs 1")
        self.client.control("reset", self.client.generation + 1)

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        if obs.shape[0] != 1:
            raise ValueError(f"RemotePolicy drives one env, got observations of shape {obs.shape}")
        return self.step({schema.OBS_STATE: np.asarray(obs[0], dtype=np.float32)})[None]  # (1, A)

    def step(self, features: Mapping[str, np.ndarray]) -> np.ndarray:
        """The action (A,) for one observation {name: array} (the server checks it against the contract:
        a wrong one raises the server's `ProtocolError`, and the session goes on)."""
        now = time.monotonic()
        generation = self.client.generation
        observation = ObservationSnapshot(dict(features), now, self.contract.task, observation_id=uuid4().hex)
        request = ChunkRequest(
            observation=observation,
            continuation=QueueSnapshot(generation, 0, 0, None, None, ()),
            request_id=uuid4().hex,
            generation=generation,
            mode=ExecutionMode.CHUNK,
            delay=0,
            submitted_at=now,
        )
        chunk = self.client.infer(request)  # checked by the client: (1, A) float32
        action: np.ndarray = chunk.canonical_actions[0].numpy()  # (A,)
        return action

    def close(self) -> None:
        """End the session (the server is free for another client)."""
        self.client.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

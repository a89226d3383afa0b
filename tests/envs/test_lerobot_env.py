"""LeRobot integration: EnvConfig "door_open" registered on import, described by `sim_settings()` (LeRobot
0.7), built by LeRobot's own `make_env` in this process and in worker processes."""

from __future__ import annotations

import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

import sim_envs.lerobot_envs as le
from dataset_tools import schema
from sim_envs.tasks import get_task


def test_config_registered_and_described_by_sim_settings() -> None:
    assert EnvConfig.get_choice_class("door_open") is le.DoorOpenEnvConfig
    cfg = le.DoorOpenEnvConfig(render_width=64, render_height=48)
    assert cfg.type == "door_open" and cfg.fps == 10
    assert cfg.features[OBS_STATE].shape == (18,) and cfg.features[ACTION].shape == (6,)
    assert cfg.features[OBS_IMAGE].shape == (48, 64, 3)
    # no override of LeRobot's env builders: make_env refuses a config that overrides create_envs
    assert type(cfg).create_envs is EnvConfig.create_envs and type(cfg).create_env is EnvConfig.create_env
    settings = cfg.sim_settings()
    assert (settings["type"], settings["task"], settings["fps"]) == ("gym", "DoorOpenLeRobot-v0", 10)
    assert settings["control_mode"] == "delta" and settings["robot_type"] == schema.ROBOT_TYPE
    assert settings["state_names"] == schema.STATE_NAMES and settings["action_names"] == schema.ACTION_NAMES
    kwargs = settings["kwargs"]
    assert kwargs["gym_id"] == "sim_envs/DoorOpenLeRobot-v0" and kwargs["instruction"] == "open the door"
    assert kwargs["gym_kwargs"]["obs_type"] == "pixels_agent_pos"
    assert kwargs["gym_kwargs"]["max_episode_steps"] == 100
    randomized = le.DoorOpenEnvConfig(randomize="realistic").sim_settings()["kwargs"]["gym_kwargs"]
    assert randomized["randomization"] == "realistic"


@pytest.mark.parametrize(
    ("env_type", "use_async"), [("door_open", False), ("door_open", True), ("snap_on", False)]
)
@pytest.mark.slow
def test_lerobot_make_env(env_type: str, use_async: bool) -> None:
    """Async workers start without our plugin: they import the gym id's namespace (`sim_envs`)."""
    cfg = EnvConfig.get_choice_class(env_type)(render_width=32, render_height=24)
    spec = get_task(env_type)
    envs = make_env(cfg, n_envs=2, use_async_envs=use_async)
    assert list(envs) == [spec.lerobot_gym_id.split("/")[1]]
    vec = envs[spec.lerobot_gym_id.split("/")[1]][0]
    try:
        described = {f.name: f for f in vec.descriptor.features}
        assert described[OBS_STATE].names == schema.STATE_NAMES and described[OBS_IMAGE].shape == (24, 32, 3)
        assert vec.descriptor.action_feature.names == schema.ACTION_NAMES
        assert vec.descriptor.control_mode == "delta"
        assert vec.descriptor.max_episode_steps == spec.max_episode_steps
        obs, info = vec.reset(seed=[0, 1])
        assert obs[OBS_STATE].shape == (2, 18) and obs[OBS_IMAGE].shape == (2, 24, 32, 3)
        assert obs[OBS_IMAGE].dtype == np.uint8 and obs[OBS_IMAGE].std() > 1
        obs, _, _, _, info = vec.step(np.zeros((2, 6), dtype=np.float32))
        assert list(info["is_success"]) == [False, False]
        # lerobot-eval hands every sub-env's task to the policy
        assert list(vec.call("task_description")) == [spec.task] * 2
        assert len(vec.render()) == 2  # the videos' frames, from the observation
    finally:
        vec.close()

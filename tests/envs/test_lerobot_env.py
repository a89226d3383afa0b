"""LeRobot integration: EnvConfig "door_open" registered on import, works in sync and async vector envs."""

from __future__ import annotations

import numpy as np
import pytest


def test_config_registered_and_features() -> None:
    from lerobot.envs.configs import EnvConfig
    from lerobot.utils.constants import ACTION, OBS_STATE

    import sim_envs.lerobot_envs as le

    assert EnvConfig.get_choice_class("door_open") is le.DoorOpenEnvConfig
    cfg = le.DoorOpenEnvConfig()
    assert cfg.type == "door_open" and cfg.fps == 10
    assert cfg.features["agent_pos"].shape == (18,) and cfg.features[ACTION].shape == (6,)
    assert cfg.features_map["agent_pos"] == OBS_STATE
    assert cfg.gym_kwargs["obs_type"] == "lerobot" and cfg.gym_kwargs["max_episode_steps"] == 100


@pytest.mark.parametrize("use_async", [False, True])
def test_make_env_vector(use_async: bool) -> None:
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import preprocess_observation

    import sim_envs.lerobot_envs as le

    vec = make_env(le.DoorOpenEnvConfig(), n_envs=2, use_async_envs=use_async)["door_open"][0]
    try:
        obs, info = vec.reset(seed=[0, 1])
        assert obs["agent_pos"].shape == (2, 18)
        obs, _, _, _, info = vec.step(np.zeros((2, 6), dtype=np.float32))
        assert list(info["is_success"]) == [False, False]
        batch = preprocess_observation(obs)
        assert tuple(batch["observation.state"].shape) == (2, 18)
        # lerobot-eval asks every sub-env for its task (an async worker dies if it lacks one).
        assert list(vec.call("task_description")) == ["open the door"] * 2
        assert list(vec.call("task")) == ["open the door"] * 2
    finally:
        vec.close()

"""Fixtures for the env tests (headless rendering with EGL)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from sim_envs.tasks.door_open import DoorOpenEnv


@pytest.fixture(scope="module")
def env() -> DoorOpenEnv:
    e = DoorOpenEnv()
    yield e
    e.close()

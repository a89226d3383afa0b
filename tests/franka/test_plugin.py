"""LeRobot discovers the robot: a fresh interpreter that runs LeRobot's own plugin discovery knows
`--robot.type=franka_seq2seq`, and importing the plugin does not import franky (the optional extra)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
import sys
from lerobot.robots.config import RobotConfig
from lerobot.utils.import_utils import register_third_party_plugins
register_third_party_plugins()
cls = RobotConfig.get_choice_class("franka_seq2seq")
print(cls.__module__, "franky" in sys.modules)
"""


@pytest.mark.slow  # a fresh interpreter importing lerobot and torch
def test_lerobot_discovers_the_robot_without_importing_franky():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert out.stdout.split() == ["lerobot_robot_franka_seq2seq.config_franka_seq2seq", "False"], out.stderr

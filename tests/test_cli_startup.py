"""Every installed command answers `--help` at once: its module imports neither torch nor LeRobot (~5 s
here) before parsing its arguments; those come after, where the work needs them."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "lerobot", "stable_baselines3", "rerun")  # seconds to import; mujoco, gymnasium: ~0.3 s
COMMANDS = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
# Commands parsed by draccus over LeRobot's own config classes (a RobotConfig subclass), as lerobot-record
# is: their --help needs those classes, so it waits for LeRobot's import like LeRobot's commands do.
LEROBOT_CONFIG_COMMANDS = {"seq2seq-franka-deploy", "seq2seq-franka-record"}


@pytest.mark.slow  # one Python process per command
@pytest.mark.parametrize("command", sorted(set(COMMANDS) - LEROBOT_CONFIG_COMMANDS))
def test_a_command_module_imports_nothing_heavy_before_parsing(command: str) -> None:
    module, _, func = COMMANDS[command].partition(":")
    code = (
        f"import sys; import {module} as m; assert callable(m.{func}); "
        f"print(','.join(k for k in {HEAVY!r} if k in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "", f"{command} ({module}) imports {r.stdout.strip()} before parsing"

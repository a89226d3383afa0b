"""LeRobot finds the plugin by itself: distribution name, registration at discovery, policy classes."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_metadata_name_is_discoverable(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("*.whl")
    with zipfile.ZipFile(wheel) as zf:
        meta = next(n for n in zf.namelist() if n.endswith(".dist-info/METADATA"))
        name = next(line for line in zf.read(meta).decode().splitlines() if line.startswith("Name:"))
        assert any(n.startswith("sim_envs/assets/") and n.endswith(".xml") for n in zf.namelist())
    # LeRobot imports distributions whose Name starts with `lerobot_policy_` (underscores, not hyphens).
    assert name == "Name: lerobot_policy_seq2seq"


@pytest.mark.slow
def test_lerobot_discovery_registers_policies_and_env():
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "register_third_party_plugins()\n"
        "from lerobot.policies.factory import get_policy_class\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "print(get_policy_class('seq2seq').__name__, get_policy_class('bc_lstm').__name__)\n"
        "print('door_open' in EnvConfig.get_known_choices())\n"
    )
    # A fresh interpreter that never imported the plugin itself: only LeRobot's discovery can register it.
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd="/")
    assert out.stdout.split() == ["Seq2SeqPolicy", "BCLSTMPolicy", "True"], out.stderr[-2000:]

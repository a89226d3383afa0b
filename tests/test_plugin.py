"""LeRobot finds the plugin by itself: distribution name, registration at discovery, policy classes."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _wheel(out: Path) -> Path:
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out)]
    subprocess.run([*cmd, str(ROOT)], check=True, capture_output=True)
    (wheel,) = out.glob("*.whl")
    return wheel


@pytest.mark.slow
def test_wheel_metadata_name_is_discoverable(tmp_path):
    wheel = _wheel(tmp_path)
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
        name = next(line for line in zf.read(meta).decode().splitlines() if line.startswith("Name:"))
    assert any(n.startswith("sim_envs/assets/") and n.endswith(".xml") for n in names)
    configs = {Path(n).name for n in names if n.startswith("lerobot_seq2seq/configs/")}
    shipped = {p.name for p in (ROOT / "lerobot_seq2seq" / "configs").rglob("*.json")}
    assert shipped and configs >= shipped, f"package data missing: {sorted(shipped - configs)}"
    # LeRobot imports distributions whose Name starts with `lerobot_policy_` (underscores, not hyphens).
    assert name == "Name: lerobot_policy_seq2seq"


@pytest.mark.slow
def test_the_demo_runs_from_the_wheel_outside_the_repository(tmp_path):
    """The wheel's own files (unpacked with `pip install --target`, first on the path; the dependencies
    from this venv) record, train through lerobot-train and evaluate, from a folder outside the repo."""
    site = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "-q",
            "--target",
            str(site),
            str(_wheel(tmp_path)),
        ],
        check=True,
        capture_output=True,
    )
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    where = subprocess.run(
        [sys.executable, "-c", "import lerobot_seq2seq.harness.training as t; print(t.CONFIGS)"],
        cwd=work, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert Path(where.stdout.strip()).is_relative_to(site), where.stdout
    args = ["--episodes", "2", "--steps", "2", "--eval-episodes", "2", "--n-envs", "2", "--no-oracle",
            "--no-replay", "--output-dir", str(work / "demo")]  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "lerobot_seq2seq.scripts.demo", *args],
        cwd=work, env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "Seq2Seq on door_open, 2 demos, 2 steps: success " in r.stdout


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

"""Training through lerobot-train: the training configs the package ships (configs/, `config_for`) and one
run of the unchanged `lerobot-train` command in a subprocess (`train`), its log beside its output folder and
its progress lines followed. The demo, DAgger and the experiments train through it, so that every run is
the same command a user would type."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

# The training configs ship with the package (package data; the repository's configs/ links here), so that
# an installed wheel runs the demo too.
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def config_for(env: str, variant: str = "seq2seq") -> Path:
    """configs/<task>_<variant>.json, the training config the demo and docs/results.md use for a task."""
    path = CONFIGS / f"{env}_{variant}.json"
    if not path.is_file():
        have = ", ".join(sorted(p.stem for p in CONFIGS.glob("*.json")))
        raise FileNotFoundError(f"no training config {path} for task {env!r} (configs there: {have})")
    return path


def _lerobot_train() -> str:
    found = shutil.which("lerobot-train") or str(Path(sys.executable).parent / "lerobot-train")
    if not Path(found).exists():
        raise FileNotFoundError("lerobot-train not found: install the project first (`make setup`).")
    return found


def train(
    config: Path,
    dataset_root: Path,
    output_dir: Path,
    steps: int,
    batch_size: int | None,
    extra: list[str] | None = None,
    quiet: bool = False,
    scheduler: bool = True,
) -> Path:
    """Run lerobot-train as a user would (`extra`: more `--key=value` overrides, e.g. `--seed=1001`); returns
    the last checkpoint's pretrained_model folder. `quiet`: do not echo its progress lines. `scheduler`:
    fit the policy's warm-up and cosine decay to `steps` (the seq2seq family's settings; False for policy
    types without them, such as LeRobot's ACT)."""
    cmd = [
        _lerobot_train(),
        f"--config_path={config}",
        f"--dataset.repo_id=local/{dataset_root.name}",
        f"--dataset.root={dataset_root}",
        f"--output_dir={output_dir}",
        f"--steps={steps}",
        f"--save_freq={steps}",
        f"--log_freq={max(1, min(100, steps // 10))}",
    ]
    if scheduler:
        cmd += [
            f"--policy.scheduler_decay_steps={steps}",
            f"--policy.scheduler_warmup_steps={max(1, steps // 15)}",
        ]
    if batch_size is not None:
        cmd.append(f"--batch_size={batch_size}")
    cmd += list(extra or [])
    # One torch thread: the data worker needs the other core (2 threads + a worker oversubscribe 2 cores
    # and run ~4x slower here).
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1"), "OMP_NUM_THREADS": "1"}
    log = output_dir.parent / f"{output_dir.name}.log"
    print(f"    {' '.join(cmd)}\n    (full log: {log})", flush=True)
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, text=True)
        if quiet:
            proc.wait()
        else:
            _follow(log, proc)
    if proc.returncode != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"lerobot-train failed (exit {proc.returncode}); end of {log}:\n{tail}")
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def _follow(log: Path, proc: subprocess.Popen) -> None:
    """Show lerobot-train's progress bar and loss lines while it runs."""
    seen = 0
    while True:
        done = proc.poll() is not None
        text = log.read_text(errors="replace")
        new, seen = text[seen:], len(text)
        for chunk in new.replace("\r", "\n").splitlines():
            if "ot_train.py" in chunk and "step:" in chunk:
                print("    " + chunk.split("ot_train.py")[-1].split(" ", 1)[-1][:150], flush=True)
        if done:
            return
        time.sleep(2.0)

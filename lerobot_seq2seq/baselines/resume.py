"""Resumable RL runs: after each evaluation the run folder gets `resume/`, everything training needs to go on
(the agent's networks, optimisers, counters, generators and replay: each agent's `save_state`), replaced
whole (written to resume.tmp, then swapped in, its marker last). `seq2seq-rl resume --output-dir RUN` (or
train(cfg, resume=True)) restores it and goes on to total_steps, which may be raised to extend a run.

What is not kept: the episodes in flight at the interruption (their steps are counted, their transitions
are lost; a resumed run starts new episodes from seeds drawn from (seed, steps)), so a resumed run is
reproducible but not the same as an uninterrupted one. Curve and log rows past the resume state (an
interruption between an evaluation and its resume state) are dropped and measured again.
"""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any, Final

import numpy as np

from lerobot_seq2seq.baselines.config import RLConfig

RESUME_DIR: Final = "resume"
MARKER: Final = "resume.json"
# fields that may differ between a run and its resumption: how far it goes, and how many threads
MAY_CHANGE: Final = ("total_steps", "threads")
ENV_SEED_RANGE: Final = 900_000  # resume seeds stay below the evaluation seeds (EVAL_SEED_BASE = 1,000,000)


def resume_env_seed(seed: int, steps: int) -> int:
    """The first env seed of a run resumed at `steps` (reproducible, apart from the run's first)."""
    return int(np.random.SeedSequence([seed, steps]).generate_state(1)[0]) % ENV_SEED_RANGE


def check_resumable(run: Path, cfg: RLConfig) -> None:
    """Raise unless `run` holds a resume state of a run with `cfg` (every differing field named)."""
    if not (run / RESUME_DIR / MARKER).is_file():
        raise FileNotFoundError(
            f"{run / RESUME_DIR / MARKER} not found: {run} holds no resume state (a run is resumable after "
            "its first evaluation); start it again with seq2seq-rl train"
        )
    saved = json.loads((run / "run.json").read_text())
    now = asdict(cfg)
    # a field the run's run.json lacks was added since: the run was trained with its default
    defaults = {f.name: f.default for f in fields(RLConfig) if f.default is not MISSING}
    diff = [
        f"{k}: run {saved.get(k, defaults.get(k))!r}, now {now[k]!r}"
        for k in now
        if k not in MAY_CHANGE and saved.get(k, defaults.get(k)) != now[k]
    ]
    if diff:
        raise ValueError(f"{run} was trained with another config ({'; '.join(diff)}): resume it with its own")
    steps = json.loads((run / RESUME_DIR / MARKER).read_text())["interaction_steps"]
    if cfg.total_steps < steps:
        raise ValueError(
            f"total_steps={cfg.total_steps}, but {run} is already at {steps}: expected >= {steps}"
        )


def save_resume(run: Path, agent: Any, progress: dict[str, float]) -> None:
    """Write the agent's resume state (and `progress`: wall times so far) into run/resume, atomically."""
    tmp, final, old = run / f"{RESUME_DIR}.tmp", run / RESUME_DIR, run / f"{RESUME_DIR}.old"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    agent.save_state(tmp)
    (tmp / MARKER).write_text(json.dumps({"interaction_steps": int(agent.steps), **progress}))
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def load_resume(run: Path, agent: Any, cfg: RLConfig) -> dict[str, float]:
    """Restore run/resume into `agent`, drop the curve and log rows past it; returns its progress."""
    folder = run / RESUME_DIR
    if not folder.exists() and (run / f"{RESUME_DIR}.old" / MARKER).is_file():  # killed mid-swap
        (run / f"{RESUME_DIR}.old").rename(folder)
    meta = json.loads((folder / MARKER).read_text())
    steps = int(meta["interaction_steps"])
    agent.load_state(folder, resume_env_seed(cfg.seed, steps))
    if agent.steps != steps:
        raise RuntimeError(f"{folder}: the agent's state is at {agent.steps} steps, its marker says {steps}")
    _keep_rows(run / "curve.csv", steps)
    _keep_rows(run / "log.jsonl", steps)
    return {"wall_s": float(meta["wall_s"]), "eval_wall_s": float(meta["eval_wall_s"])}


def _keep_rows(path: Path, steps: int) -> None:
    """Drop the rows of a curve.csv / log.jsonl measured after `steps`."""
    if not path.is_file():
        return
    if path.suffix == ".csv":
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            fields, rows = reader.fieldnames, [r for r in reader if int(r["interaction_steps"]) <= steps]
        with path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(fields or []))
            w.writeheader()
            w.writerows(rows)
    else:
        lines = [ln for ln in path.read_text().splitlines() if json.loads(ln)["interaction_steps"] <= steps]
        path.write_text("".join(ln + "\n" for ln in lines))

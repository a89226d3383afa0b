"""Checkpoint selection by held-out plan error: the checkpoint a user gets is the one whose plans land closest
to the demonstrations it never trained on, not the last step (issue 26's first lever).

The mixture's NLL does not track the precision of its mode (docs/results.md, snap-on: two training seeds
with the same final loss, plans 3x apart), so the training loss cannot choose a checkpoint. The plan error
can, and it needs no simulator: each held-out demonstration's exploration is encoded, the skill planned,
and the planned final via-point compared with the demonstration's own final target (the sum of its
actions, the same frame as the plan: relative to the episode start). Works on real data as on simulated.

How a run gets held-out demonstrations: lerobot-train's `--dataset.episodes=[...]` trains on a subset;
every other episode of the dataset is held out. `--save_freq` keeps intermediate checkpoints
(`checkpoints/<step>/pretrained_model`). `select_checkpoint` scores each, links the best as
`checkpoints/selected` (like LeRobot's `last`), writes `selection.json` into the run folder and records the
choice in the selected checkpoint's model card.

Score: the mean over held-out episodes of max(position error / tol_position, rotation error / tol_rotation),
the plan's final error in units of the skill's tolerance (the worse of the two); lower is better. The errors
are planar by default (x-y distance and yaw: what a hidden planar pose decides; `planar=False` takes every
coordinate).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from dataset_tools import schema
from dataset_tools.reader import load_info, read_episodes
from dataset_tools.writer import write_text_atomic
from lerobot_seq2seq.harness.checkpoints import LoadedPolicy, load_checkpoint
from lerobot_seq2seq.model_card import record_selection

# (m, rad): the snap-on's measured tolerance of its skill (docs/results.md: +-3 mm in x, +-2-3 mm in y,
# about 1 degree of yaw); a task that tolerates more can say so (`--tolerance`).
DEFAULT_TOLERANCE: tuple[float, float] = (0.003, math.radians(1.0))
SELECTED = "selected"
SELECTION_FILE = "selection.json"


@dataclass
class CheckpointScore:
    """One checkpoint's plan error on the held-out demonstrations."""

    step: int
    path: str
    score: float  # mean of max(|dp| / tol_p, |dr| / tol_r) over the held-out episodes
    position_mm_median: float
    position_mm_p90: float
    rotation_deg_median: float
    rotation_deg_p90: float


@dataclass
class Selection:
    """What `select_checkpoint` chose, and every candidate's score (step order)."""

    run: str
    selected_step: int
    selected_path: str
    held_out_episodes: list[int]
    tolerance: list[float]  # (m, rad)
    candidates: list[CheckpointScore]
    planar: bool = True  # errors in the table plane (x-y distance, yaw), else over all six coordinates

    @property
    def best(self) -> CheckpointScore:
        return next(c for c in self.candidates if c.step == self.selected_step)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def card_summary(self) -> dict[str, Any]:
        """The facts a model card records of the selection."""
        b = self.best
        return {
            "selected_step": self.selected_step,
            "candidate_steps": [c.step for c in self.candidates],
            "held_out_episodes": len(self.held_out_episodes),
            "score": round(b.score, 4),
            "position_mm_median": round(b.position_mm_median, 2),
            "position_mm_p90": round(b.position_mm_p90, 2),
            "rotation_deg_median": round(b.rotation_deg_median, 3),
            "rotation_deg_p90": round(b.rotation_deg_p90, 3),
            "errors": "planar: x-y distance and yaw" if self.planar else "all six pose coordinates",
            "tolerance_mm_deg": [
                round(1000 * self.tolerance[0], 2),
                round(math.degrees(self.tolerance[1]), 3),
            ],
        }


class Demonstration(Protocol):
    """What a plan is compared with: a recorded episode (dataset_tools Episode, a sim EpisodeRecord)."""

    states: np.ndarray  # (T, 18)
    actions: np.ndarray  # (T, 6)
    phases: np.ndarray  # (T,) 0 exploration, then 1 skill


def final_target_deltas(loaded: LoadedPolicy, episodes: Sequence[Demonstration]) -> np.ndarray:
    """(N, 6) planned final via-point minus each demonstration's final target (m, rad; the frame of the
    via-points: relative to the episode start), the plan made from the demonstration's own exploration.
    `loaded`: a seq2seq checkpoint (harness.checkpoints.load_checkpoint)."""
    out = np.zeros((len(episodes), schema.ACTION_DIM))
    for i, ep in enumerate(episodes):
        n_e = int(np.count_nonzero(np.asarray(ep.phases).reshape(-1) == schema.PHASE_EXPLORATION))
        states = torch.as_tensor(np.asarray(ep.states[:n_e], dtype=np.float32))
        obs = loaded.pre({schema.OBS_STATE: states})[schema.OBS_STATE][None]  # (1, T, 18) standardised
        act = torch.as_tensor(np.asarray(ep.actions[:n_e], dtype=np.float32))[None]  # (1, T, 6)
        with torch.no_grad():
            vp, length = loaded.policy.plan_from_exploration(obs, act, torch.tensor([n_e]))  # (1, M, 6)
        final = vp[0, int(length[0]) - 1].numpy()  # (6,)
        out[i] = final - np.asarray(ep.actions, dtype=np.float64).sum(axis=0)  # the demo's final target
    return out


def final_target_errors(loaded: Any, episodes: Sequence[Demonstration], planar: bool = True) -> np.ndarray:
    """(N, 2) position (m) and rotation (rad) errors of `final_target_deltas`: with `planar` (default) the
    error in the table plane, |(dx, dy)| and |d rz| (yaw), which is what a hidden planar pose (the door's
    and the rail's x, y, yaw) decides; else the norms of all three position and rotation coordinates
    (the press depth and tilts of a compliant skill then count too, though the controller absorbs them)."""
    d = final_target_deltas(loaded, episodes)  # (N, 6)
    if planar:
        return np.stack([np.linalg.norm(d[:, :2], axis=1), np.abs(d[:, 5])], axis=1)
    return np.stack([np.linalg.norm(d[:, :3], axis=1), np.linalg.norm(d[:, 3:], axis=1)], axis=1)


def score(errors: np.ndarray, tolerance: tuple[float, float] = DEFAULT_TOLERANCE) -> float:
    """Mean over episodes of the worse of position / tol and rotation / tol (errors (N, 2))."""
    return float(np.maximum(errors[:, 0] / tolerance[0], errors[:, 1] / tolerance[1]).mean())


def run_checkpoints(run: str | Path) -> list[tuple[int, Path]]:
    """(step, pretrained_model folder) of every checkpoint lerobot-train saved in `run`, in step order."""
    found = []
    for d in sorted((Path(run) / "checkpoints").glob("[0-9]*")):
        ckpt = d / "pretrained_model"
        if d.name.isdigit() and (ckpt / "config.json").is_file():
            found.append((int(d.name), ckpt))
    return found


def held_out_episodes(run: str | Path, dataset_root: str | Path | None = None) -> tuple[Path, list[int]]:
    """The dataset a run trained on and its episodes the run did not train on (its train_config.json's
    `dataset.episodes` against the dataset's `total_episodes`). ValueError when there are none."""
    run = Path(run)
    ckpts = run_checkpoints(run)
    if not ckpts:
        raise FileNotFoundError(
            f"{run}: no checkpoints/<step>/pretrained_model folders; expected a lerobot-train output folder "
            "(train with --save_freq below --steps to get several checkpoints to choose from)"
        )
    train_cfg = json.loads((ckpts[-1][1] / "train_config.json").read_text())
    ds = train_cfg.get("dataset") or {}
    root = Path(dataset_root or ds.get("root") or "")
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(
            f"{run}: its training dataset {str(root)!r} is not a local LeRobot dataset (no meta/info.json): "
            "pass the dataset's root (--dataset-root)"
        )
    total = int(load_info(root)["total_episodes"])
    trained = ds.get("episodes")
    held = sorted(set(range(total)) - set(int(e) for e in trained)) if trained is not None else []
    if not held:
        raise ValueError(
            f"{run} trained on every episode of {root} ({total}): nothing is held out to select on. "
            "Train with --dataset.episodes=[...] leaving some whole episodes out (e.g. the last 10%)."
        )
    return root, held


def select_checkpoint(
    run: str | Path,
    dataset_root: str | Path | None = None,
    tolerance: tuple[float, float] = DEFAULT_TOLERANCE,
    device: str = "cpu",
    planar: bool = True,
) -> Selection:
    """Score every checkpoint of the lerobot-train output `run` on its held-out demonstrations, link the best
    as checkpoints/selected, write selection.json and record the choice in the selected card."""
    run = Path(run)
    root, held = held_out_episodes(run, dataset_root)
    episodes = read_episodes(root, held)
    candidates = []
    for step, ckpt in run_checkpoints(run):
        loaded = load_checkpoint(ckpt, device=device)
        if loaded.policy.name != "seq2seq":
            raise ValueError(f"{ckpt} is a {loaded.policy.name!r} policy: selection plans with seq2seq only")
        err = final_target_errors(loaded, episodes, planar)
        candidates.append(
            CheckpointScore(
                step=step,
                path=str(ckpt),
                score=score(err, tolerance),
                position_mm_median=float(1000 * np.median(err[:, 0])),
                position_mm_p90=float(1000 * np.percentile(err[:, 0], 90)),
                rotation_deg_median=float(np.degrees(np.median(err[:, 1]))),
                rotation_deg_p90=float(np.degrees(np.percentile(err[:, 1], 90))),
            )
        )
    best = min(candidates, key=lambda c: (c.score, -c.step))  # ties: the later step
    sel = Selection(
        run=str(run),
        selected_step=best.step,
        selected_path=best.path,
        held_out_episodes=held,
        tolerance=list(tolerance),
        candidates=candidates,
        planar=planar,
    )
    link = run / "checkpoints" / SELECTED
    tmp = link.with_name(f".{SELECTED}.tmp")
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    tmp.symlink_to(Path(best.path).parent.name)  # relative, like LeRobot's `last`
    os.replace(tmp, link)
    record_selection(best.path, sel.card_summary())
    write_text_atomic(run / SELECTION_FILE, json.dumps(sel.to_dict(), indent=2) + "\n")
    return sel


def selected_checkpoint(run: str | Path) -> Path:
    """The pretrained_model folder `select_checkpoint` chose for `run`."""
    ckpt = Path(run) / "checkpoints" / SELECTED / "pretrained_model"
    if not (ckpt / "config.json").is_file():
        raise FileNotFoundError(f"{run}: no checkpoints/{SELECTED}: run seq2seq-select on it first")
    return ckpt

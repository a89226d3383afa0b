"""The episode table: every training episode in memory, so that one frame is one (exploration, skill) pair.

Letters: E episodes in the table, B batch, T max exploration steps, M max skill steps, O observation size
(18), A action size (6), N frames of a data file.

LeRobot hands a policy frames; each Seq2Seq training sample is a whole episode. So the policy reads its
training dataset's episodes once, when it is created (`EpisodeTable.from_dataset`, through the dataset
metadata LeRobot gives it: the data files it lists, three columns of them), and a training frame only brings
its `episode_index`, which the preprocessor passes through. The table holds each episode's exploration
(phase 0) left-aligned in (E, T, .) and its skill (phase 1) in (E, M, .), zero-padded: O(total frames),
nothing per frame. `EpisodeTable.batch` gathers a batch's pairs with one index per tensor.

The via-points are the controller's target poses relative to the episode start, p = cumsum(a)
(dataset_tools.schema), so the skill targets need the exploration actions too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dataset_tools import schema


@dataclass
class EpisodeBatch:
    explore_obs: Tensor  # (B, T, O), standardised by the processor's normaliser
    explore_act: Tensor  # (B, T, A), physical displacements
    explore_mask: Tensor  # (B, T) bool
    skill_prev: Tensor  # (B, M, A) p_{m-1}: target pose before skill step m (p_0: end of exploration)
    skill_target: Tensor  # (B, M, A) p_m
    skill_mask: Tensor  # (B, M) bool

    @property
    def explore_lengths(self) -> Tensor:
        return self.explore_mask.sum(dim=1)  # (B,)


@dataclass
class TrainingEpisodes:
    """What the policy keeps from its training data: the exploration bank and via-point statistics."""

    bank_actions: np.ndarray  # (E, T, A) expert exploration actions, zero-padded
    bank_lengths: np.ndarray  # (E,)
    bank_start: np.ndarray  # (E, 6) the EE pose each exploration started from (m, rad), physical units
    action_scale: np.ndarray  # (A,) std of the actions
    viapoint_loc: np.ndarray  # (A,) mean of the via-points
    viapoint_scale: np.ndarray  # (A,) std of the via-points


def _data_files(meta: Any) -> list[Path]:
    """The data files of the dataset, as its metadata lists them (`meta.episodes`, `meta.data_path`)."""
    episodes = meta.episodes
    pairs = sorted(
        {
            (int(c), int(f))
            for c, f in zip(episodes["data/chunk_index"], episodes["data/file_index"], strict=True)
        }
    )
    return [Path(meta.root) / meta.data_path.format(chunk_index=c, file_index=f) for c, f in pairs]


def _read_columns(meta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """states (N, O), actions (N, A), phases (N,), episode_index (N,), frame_index (N,) of every frame,
    sorted by (episode, frame). Only these columns are read (a legacy observation.context is not)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = _data_files(meta)
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise FileNotFoundError(
            f"The dataset metadata at {meta.root} lists data files that are not there: {missing[:5]}. "
            "Expected a complete local LeRobot v3 dataset: is --dataset.root right (the download complete)?"
        )
    cols = [schema.OBS_STATE, schema.ACTION, schema.PHASE, "episode_index", "frame_index"]
    tables = [pq.read_table(f, columns=cols) for f in files]

    def column(name: str) -> np.ndarray:
        parts = []
        for t in tables:
            col = t.column(name).combine_chunks()
            nested = pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type)
            parts.append((col.flatten() if nested else col).to_numpy(zero_copy_only=False))
        return np.concatenate(parts)

    n = sum(len(t) for t in tables)
    states = column(schema.OBS_STATE).reshape(n, schema.STATE_DIM).astype(np.float32)
    actions = column(schema.ACTION).reshape(n, schema.ACTION_DIM).astype(np.float32)
    phases = column(schema.PHASE).reshape(n).astype(np.float32)
    episodes, frames = column("episode_index").astype(np.int64), column("frame_index").astype(np.int64)
    order = np.lexsort((frames, episodes))
    return states[order], actions[order], phases[order], episodes[order], frames[order]


class EpisodeTable:
    """Every episode of a dataset as padded (exploration, skill) tensors, addressed by `episode_index`.

    `explore_obs` holds the observations already standardised by `standardize` (see `from_dataset`), so
    training reads the same numbers `select_action` gets from the preprocessor at run time.
    """

    def __init__(
        self,
        episode_index: Tensor,  # (E,) dataset episode index of each row
        explore_obs: Tensor,  # (E, T, O)
        explore_act: Tensor,  # (E, T, A)
        explore_len: Tensor,  # (E,)
        skill_prev: Tensor,  # (E, M, A)
        skill_target: Tensor,  # (E, M, A)
        skill_len: Tensor,  # (E,)
    ) -> None:
        self.episode_index = episode_index
        self.explore_obs, self.explore_act, self.explore_len = explore_obs, explore_act, explore_len
        self.skill_prev, self.skill_target, self.skill_len = skill_prev, skill_target, skill_len
        size = int(episode_index.max()) + 1 if len(episode_index) else 0
        self.row_of = torch.full((size,), -1, dtype=torch.long)  # (max episode index + 1,) -1: not in table
        self.row_of[episode_index] = torch.arange(len(episode_index))

    def __len__(self) -> int:
        return len(self.episode_index)

    @property
    def device(self) -> torch.device:
        return self.explore_obs.device

    def to(self, device: torch.device | str) -> EpisodeTable:
        t = EpisodeTable.__new__(EpisodeTable)
        for name, value in vars(self).items():
            setattr(t, name, value.to(device))
        return t

    def rows(self, episode_index: Tensor) -> Tensor:
        """Table rows (B,) of dataset episodes (B,); a KeyError naming those the table does not hold."""
        idx = episode_index.reshape(-1).long().to(self.row_of.device)  # (B,)
        inside = (idx >= 0) & (idx < len(self.row_of))
        rows = torch.where(inside, self.row_of[idx.clamp(0, max(len(self.row_of) - 1, 0))], -1)  # (B,)
        if bool((rows < 0).any()):
            bad = sorted(set(idx[rows < 0].tolist()))
            raise KeyError(
                f"episode_index {bad[:10]} of this batch is not in the policy's episode table, which holds "
                f"the {len(self)} episodes of the dataset the policy was created with: train on the dataset "
                "the policy was made from (make_policy(cfg, ds_meta=<that dataset's metadata>))."
            )
        return rows

    def batch(self, rows: Tensor) -> EpisodeBatch:
        """The (exploration, skill) pairs of table rows (B,)."""
        T, M = self.explore_obs.shape[1], self.skill_prev.shape[1]
        explore_len, skill_len = self.explore_len[rows], self.skill_len[rows]  # (B,)
        return EpisodeBatch(
            explore_obs=self.explore_obs[rows],  # (B, T, O)
            explore_act=self.explore_act[rows],  # (B, T, A)
            explore_mask=torch.arange(T, device=rows.device) < explore_len.unsqueeze(1),  # (B, T)
            skill_prev=self.skill_prev[rows],  # (B, M, A)
            skill_target=self.skill_target[rows],  # (B, M, A)
            skill_mask=torch.arange(M, device=rows.device) < skill_len.unsqueeze(1),  # (B, M)
        )

    @classmethod
    def from_dataset(
        cls,
        meta: Any,
        max_explore: int,
        max_skill: int,
        standardize: Callable[[Tensor], Tensor],
    ) -> tuple[EpisodeTable, TrainingEpisodes]:
        """The table of every episode of the dataset whose `LeRobotDatasetMetadata` is `meta`, and what the
        policy keeps of them. `standardize` maps raw observation.state (N, O) to what the preprocessor
        makes of it. One ValueError lists every episode the policy cannot train on."""
        states, actions, phases, episodes, _ = _read_columns(meta)
        starts = np.flatnonzero(np.r_[True, episodes[1:] != episodes[:-1]])  # (E,) first frame of each
        ends = np.r_[starts[1:], len(episodes)]
        E = len(starts)
        explore_obs = np.zeros((E, max_explore, schema.STATE_DIM), np.float32)
        explore_act = np.zeros((E, max_explore, schema.ACTION_DIM), np.float32)
        skill_prev = np.zeros((E, max_skill, schema.ACTION_DIM), np.float32)
        skill_target = np.zeros((E, max_skill, schema.ACTION_DIM), np.float32)
        explore_len, skill_len = np.zeros(E, np.int64), np.zeros(E, np.int64)
        start_pose = np.full((E, schema.POSE_DIM), np.nan, np.float32)  # (E, 6)
        viapoints, problems = [], []
        std_states = standardize(torch.from_numpy(states)).numpy()  # (N, O), once for the whole dataset
        for r, (a, b) in enumerate(zip(starts, ends, strict=True)):
            ep, ph = int(episodes[a]), phases[a:b]
            explore = ph < 0.5
            n_e, n_s = int(explore.sum()), int((~explore).sum())
            if n_e == 0 or n_s == 0 or not explore[:n_e].all():
                problems.append(
                    f"episode {ep}: not exploration then skill (exploration frames {n_e}, skill frames {n_s})"
                )
                continue
            if n_e > max_explore or n_s > max_skill:
                problems.append(
                    f"episode {ep}: {n_e} exploration and {n_s} skill frames, more than "
                    f"max_exploration_steps={max_explore} / max_skill_steps={max_skill}"
                )
                continue
            act = torch.from_numpy(actions[a:b])  # (n, A)
            target = torch.cumsum(act, dim=0)  # (n, A) target pose after each frame's action
            explore_obs[r, :n_e] = std_states[a : a + n_e]
            explore_act[r, :n_e] = actions[a : a + n_e]
            skill_target[r, :n_s] = target[n_e:].numpy()
            skill_prev[r, :n_s] = (target - act)[n_e:].numpy()
            explore_len[r], skill_len[r] = n_e, n_s
            start_pose[r] = states[a, schema.POSE_SLICE]
            viapoints.append(schema.viapoints_from_actions(actions[a:b])[n_e - 1 :])  # p_0 .. p_M
        if problems:
            raise ValueError(
                f"The policy cannot train on {len(problems)} episode(s) of {meta.root}: "
                + "; ".join(problems[:20])
                + (f"; ... {len(problems) - 20} more" if len(problems) > 20 else "")
                + ". Run `seq2seq-dataset validate` on the dataset, or raise "
                "--policy.max_exploration_steps / --policy.max_skill_steps."
            )
        vp = np.concatenate(viapoints)  # (sum of M + 1, A)
        table = cls(
            torch.from_numpy(episodes[starts]),
            torch.from_numpy(explore_obs),
            torch.from_numpy(explore_act),
            torch.from_numpy(explore_len),
            torch.from_numpy(skill_prev),
            torch.from_numpy(skill_target),
            torch.from_numpy(skill_len),
        )
        kept = TrainingEpisodes(
            bank_actions=explore_act,
            bank_lengths=explore_len,
            bank_start=start_pose,
            action_scale=np.maximum(actions.std(axis=0), 1e-4).astype(np.float32),
            viapoint_loc=vp.mean(axis=0).astype(np.float32),
            viapoint_scale=np.maximum(vp.std(axis=0), 1e-4).astype(np.float32),
        )
        return table, kept


def batch_fields() -> list[str]:
    """The names of `EpisodeBatch`'s tensors (for tests and comparisons)."""
    return [f.name for f in fields(EpisodeBatch)]

"""From LeRobot samples to (exploration, skill) pairs, and from dataset files to the exploration bank.

Letters: B batch, W window length (see configuration_seq2seq), T max exploration steps, M max skill
steps, O observation size (18), A action size (6).

A training window holds one whole episode (see configuration_seq2seq) at an arbitrary offset, with
`*_is_pad` marking frames outside the episode. `split_windows` re-aligns it: the exploration frames
(phase 0) go left-aligned into (B, T, .) and the skill frames (phase 1) into (B, M, .), right-padded.
With `episode_context` a sample is one frame whose `observation.context` holds its whole episode
(dataset_tools.schema): `split_context` unpacks it into the same (B, L, .) layout and hands it to
`split_windows`, so both data paths produce the same pairs.
The via-points are the controller's target poses relative to the episode start, p = cumsum(a)
(dataset_tools.schema), so the skill targets need the exploration actions too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
from torch import Tensor

from dataset_tools import schema


@dataclass
class EpisodeBatch:
    explore_obs: Tensor  # (B, T, O), standardised by the processor
    explore_act: Tensor  # (B, T, A), physical displacements
    explore_mask: Tensor  # (B, T) bool
    skill_prev: Tensor  # (B, M, A) p_{m-1}: target pose before skill step m (p_0: end of exploration)
    skill_target: Tensor  # (B, M, A) p_m
    skill_mask: Tensor  # (B, M) bool

    @property
    def explore_lengths(self) -> Tensor:
        return self.explore_mask.sum(dim=1)  # (B,)


def _left_align(x: Tensor, select: Tensor, size: int) -> Tensor:
    """Gather the frames where `select` (B, W) is True, in order, into (B, size, D); zeros elsewhere."""
    B, W, D = x.shape
    pos = torch.cumsum(select.long(), dim=1) - 1  # (B, W) slot of each selected frame
    index = torch.where(select, pos, torch.full_like(pos, size))  # (B, W) unselected -> dump slot
    out = x.new_zeros(B, size + 1, D)  # (B, size + 1, D)
    out.scatter_(1, index.unsqueeze(-1).expand(B, W, D), x * select.unsqueeze(-1))
    return out[:, :size]  # (B, size, D)


def split_windows(
    state: Tensor, action: Tensor, phase: Tensor, is_pad: Tensor, max_explore: int, max_skill: int
) -> EpisodeBatch:
    """Split episode windows into exploration and skill parts.

    Args:
        state: (B, W, O) observation.state; action: (B, W, A); phase: (B, W, 1) or (B, W);
        is_pad: (B, W) bool, True for frames outside the episode.
    """
    valid = ~is_pad.bool()  # (B, W)
    phase = phase.reshape(valid.shape)  # (B, W)
    explore = valid & (phase < 0.5)  # (B, W)
    skill = valid & (phase >= 0.5)  # (B, W)
    n_explore, n_skill = explore.sum(dim=1), skill.sum(dim=1)  # (B,)
    problems = []
    if bool((n_explore == 0).any()) or bool((n_skill == 0).any()):
        problems.append(
            f"every episode needs exploration (phase 0) then skill (phase 1) frames; got exploration "
            f"lengths {n_explore.tolist()} and skill lengths {n_skill.tolist()} in this batch"
        )
    if int(n_explore.max()) > max_explore:
        problems.append(
            f"an exploration part has {int(n_explore.max())} frames > max_exploration_steps={max_explore}"
        )
    if int(n_skill.max()) > max_skill:
        problems.append(f"a skill part has {int(n_skill.max())} frames > max_skill_steps={max_skill}")
    if problems:
        raise ValueError(
            "Bad training window: " + "; ".join(problems) + ". Run `seq2seq-dataset validate` on the "
            "dataset, or raise the policy's max_exploration_steps / max_skill_steps. With anchor_frames > 0 "
            "only the first anchor_frames frames of an episode may anchor a window: lerobot-train's sampler "
            "ensures it; a hand-made DataLoader needs lerobot's EpisodeAwareSampler(..., "
            "drop_n_last_frames=config.drop_n_last_frames)."
        )
    act = action * valid.unsqueeze(-1)  # (B, W, A) pads contribute no displacement
    target = torch.cumsum(act, dim=1)  # (B, W, A) target pose after each frame's action
    prev = target - act  # (B, W, A) target pose before it
    return EpisodeBatch(
        explore_obs=_left_align(state, explore, max_explore),
        explore_act=_left_align(act, explore, max_explore),
        explore_mask=_left_align(explore.unsqueeze(-1).float(), explore, max_explore)[..., 0] > 0.5,
        skill_prev=_left_align(prev, skill, max_skill),
        skill_target=_left_align(target, skill, max_skill),
        skill_mask=_left_align(skill.unsqueeze(-1).float(), skill, max_skill)[..., 0] > 0.5,
    )


def split_context(context: Tensor, max_explore: int, max_skill: int) -> EpisodeBatch:
    """Split single-frame samples' episode contexts (B, L * C), state part standardised, into pairs."""
    B, L = context.shape[0], schema.context_frames_of(tuple(context.shape[1:]))
    ctx = context.reshape(B, L, schema.CONTEXT_CHANNELS)  # (B, L, C)
    return split_windows(
        ctx[..., schema.CONTEXT_STATE],  # (B, L, O)
        ctx[..., schema.CONTEXT_ACTION],  # (B, L, A)
        ctx[..., schema.CONTEXT_PHASE],  # (B, L)
        ctx[..., schema.CONTEXT_VALID] < 0.5,  # (B, L) padding rows
        max_explore,
        max_skill,
    )


@dataclass
class TrainingEpisodes:
    """What the policy keeps from its training data: the exploration bank and via-point statistics."""

    bank_actions: np.ndarray  # (N, T, A) expert exploration actions, zero-padded
    bank_lengths: np.ndarray  # (N,)
    action_scale: np.ndarray  # (A,) std of the actions
    viapoint_loc: np.ndarray  # (A,) mean of the via-points
    viapoint_scale: np.ndarray  # (A,) std of the via-points


def read_training_episodes(
    root: str | Path, max_explore: int, max_skill: int, min_frames: int = 1
) -> TrainingEpisodes:
    """Read actions and phases of every episode of a local LeRobot dataset (all data parquet files).

    `min_frames` is the shortest episode the policy's window setting accepts (see `anchor_frames`).
    """
    files = sorted(Path(root, "data").glob("chunk-*/*.parquet"))
    if not files:
        raise FileNotFoundError(
            f"No data files under {Path(root, 'data')}: expected a LeRobot v3 dataset "
            "(data/chunk-*/file-*.parquet). Is --dataset.root right?"
        )
    cols = [schema.ACTION, schema.PHASE, "episode_index", "frame_index"]
    tables = [pq.read_table(f, columns=cols) for f in files]
    actions = np.concatenate([np.stack(t[schema.ACTION].to_numpy(zero_copy_only=False)) for t in tables])
    phases = np.concatenate([np.stack(t[schema.PHASE].to_numpy(zero_copy_only=False)) for t in tables])
    episodes = np.concatenate([t["episode_index"].to_numpy() for t in tables])
    frames = np.concatenate([t["frame_index"].to_numpy() for t in tables])
    order = np.lexsort((frames, episodes))
    actions, phases, episodes = actions[order].astype(np.float32), phases[order].reshape(-1), episodes[order]

    bank, lengths, viapoints = [], [], []
    for ep in np.unique(episodes):
        sel = episodes == ep
        a, ph = actions[sel], phases[sel]
        explore = ph < 0.5
        n_e, n_s = int(explore.sum()), int((~explore).sum())
        if n_e == 0 or n_s == 0 or not explore[:n_e].all():
            raise ValueError(
                f"Episode {int(ep)} of {root} is not exploration-then-skill (exploration frames {n_e}, "
                f"skill frames {n_s}): run `seq2seq-dataset validate --root {root}`."
            )
        if n_e > max_explore or n_s > max_skill:
            raise ValueError(
                f"Episode {int(ep)} of {root} has {n_e} exploration and {n_s} skill frames; the policy "
                f"accepts at most max_exploration_steps={max_explore} and max_skill_steps={max_skill}: "
                "raise them (--policy.max_exploration_steps=..., --policy.max_skill_steps=...)."
            )
        if len(a) < min_frames:
            raise ValueError(
                f"Episode {int(ep)} of {root} has {len(a)} frames, but with anchor_frames set, every episode "
                f"needs at least {min_frames} (= max_exploration_steps + max_skill_steps - anchor_frames + 1)"
                ": "
                "raise --policy.anchor_frames or set it to 0."
            )
        padded = np.zeros((max_explore, a.shape[1]), dtype=np.float32)
        padded[:n_e] = a[:n_e]
        bank.append(padded)
        lengths.append(n_e)
        targets = schema.viapoints_from_actions(a)  # (n, A)
        viapoints.append(targets[n_e - 1 :])  # p_0 .. p_M
    vp = np.concatenate(viapoints)
    return TrainingEpisodes(
        bank_actions=np.stack(bank),
        bank_lengths=np.asarray(lengths, dtype=np.int64),
        action_scale=np.maximum(actions.std(axis=0), 1e-4).astype(np.float32),
        viapoint_loc=vp.mean(axis=0).astype(np.float32),
        viapoint_scale=np.maximum(vp.std(axis=0), 1e-4).astype(np.float32),
    )

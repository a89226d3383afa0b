"""Seq2Seq imitation learning (Yang et al., ICRA 2023): explore, encode a belief, decode skill via-points.

Letters: B batch (envs), E episodes, T exploration steps, M skill steps, O observation size (18),
A action / via-point size (6), Z latent size, K mixture components, H model width.

`Seq2Seq` is the tensor code (encoder Eq. 4, MDN decoder Eq. 5, losses Eq. 6-7); `Seq2SeqPolicy` is the
LeRobot wrapper that owns the episode table (training), the exploration bank, the per-env execution state
and the loss bookkeeping.

Departures from the paper, all flagged where they happen:
- via-points are the controller's target poses relative to the episode start, integrated from the actions;
  they are standardised with statistics fixed from the training data when the policy is created (the
  processor cannot do it: via-points are not a dataset column);
- the skill length M is predicted from z_T (a classifier over 1..max_skill_steps), so it need not be fixed;
- Eq. 6's sum over steps is averaged over valid steps;
- before exploring, the policy servoes to the pose its chosen exploration started from when the robot starts
  elsewhere (`Seq2SeqConfig.homing`; the paper's robot starts at home);
- optionally, training pairs are shown under random rigid planar transforms of the whole scene
  (`Seq2SeqConfig.augment_planar`, lerobot_seq2seq/symmetry.py; off by default).
"""

from __future__ import annotations

import copy
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F
from huggingface_hub import save_torch_state_dict
from lerobot.distributed import is_main_process
from lerobot.policies import ChunkPolicySpec
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from dataset_tools import schema

from .backbones import TransformerDecoder, make_backbones
from .configuration_seq2seq import Seq2SeqConfig, check_state_batch, restore_legacy_defaults
from .episodes import EpisodeBatch, EpisodeTable
from .mdn import MixtureDensityHead, masked_nll, mixture, mode_of_most_likely
from .model_card import ModelCardMixin
from .planner import GreedyTransformerPlanner
from .processor_seq2seq import state_standardizer
from .symmetry import PlanarTransforms, transform_actions, transform_relative, transform_states

logger = logging.getLogger(__name__)


def pose_features(obs: Tensor, names: list[str], contact: ContactSpec | None = None) -> Tensor:
    """The geometry features `names` (Seq2SeqConfig.encoder_features) of explorations (B, T, O), the
    observation standardised and its wrench not referenced: (B, T, 6k), in the observation's units
    (standardised pose differences), before their per-step standardisation. "pose_from_contact" needs
    `contact` (where the first touch is: the force's change from the start reading, in N)."""
    pose = obs[..., schema.POSE_SLICE]  # (B, T, 6)

    def from_contact() -> Tensor:
        if contact is None:
            raise ValueError("pose_from_contact needs the contact threshold and the wrench scale (contact=)")
        w = obs[..., schema.WRENCH_SLICE][..., :3]  # (B, T, 3) force, standardised
        ref = Seq2Seq.start_reference(w, contact.frames)  # (B, T, 3) causal start reading
        force = ((w - ref) * contact.force_scale).norm(dim=-1)  # (B, T) N, the change since the start
        touched = (force > contact.threshold).cumsum(dim=1) > 0  # (B, T) at or after the first touch
        onset = touched.to(torch.int64).argmax(dim=1)  # (B,) first touch (0 where none: masked below)
        at_onset = pose.gather(1, onset.view(-1, 1, 1).expand(-1, 1, pose.shape[-1]))  # (B, 1, 6)
        return torch.where(touched.unsqueeze(-1), pose - at_onset, torch.zeros_like(pose))  # (B, T, 6)

    made = {
        "pose_increment": lambda: torch.diff(pose, dim=1, prepend=pose[:, :1]),  # (B, T, 6) p_t - p_{t-1}
        "pose_from_start": lambda: pose - pose[:, :1],  # (B, T, 6) p_t - p_0
        "pose_from_contact": from_contact,  # (B, T, 6) p_t - p_{t_c} from the first touch t_c on, else 0
    }
    return torch.cat([made[name]() for name in names], dim=-1)  # (B, T, 6k)


@dataclass(frozen=True)
class ContactSpec:
    """What counts as the first touch for "pose_from_contact": the force's change from the start reading
    (the mean of the first `frames` readings, causally) above `threshold` N; `force_scale` (3,) turns the
    standardised force back into N (the preprocessor's std)."""

    threshold: float
    frames: int
    force_scale: Tensor


class Seq2Seq(nn.Module):
    """Encoder-decoder with a mixture-density head over standardised via-points."""

    action_scale: Tensor
    viapoint_loc: Tensor
    viapoint_scale: Tensor
    wrench_scale: Tensor
    feature_loc: Tensor  # (T, F), registered only with encoder_features
    feature_scale: Tensor

    def __init__(self, config: Seq2SeqConfig) -> None:
        super().__init__()
        self.config = config
        A = schema.ACTION_DIM
        F_ = schema.POSE_DIM * len(config.encoder_features)  # geometry channels (encoder_features)
        self.encoder, self.decoder = make_backbones(schema.STATE_DIM + F_ + A, A, config)
        self.head = MixtureDensityHead(config.dim_model, A, config.n_components, config.min_std)
        # M, the skill length, predicted from the belief (a departure: the paper does not say how M is set).
        self.length_head = nn.Sequential(
            nn.Linear(config.latent_dim, config.dim_model),
            nn.GELU(),
            nn.Linear(config.dim_model, config.max_skill_steps),
        )
        # Eq. 7 on a wide belief (latent_dim > 3, oracle_weight > 0): the supervised estimate is a linear 3-D
        # head of z_T, not z_T itself (a departure, issue 26's lever 4; with latent_dim == 3 z_T is the
        # estimate, as in the paper, and no head exists, so such checkpoints load as before).
        self.oracle_head = (
            nn.Linear(config.latent_dim, schema.HIDDEN_DIM)
            if config.oracle_weight > 0 and config.latent_dim != schema.HIDDEN_DIM
            else None
        )
        # Fixed from the training data at creation, saved with the checkpoint (see module docstring).
        self.register_buffer("action_scale", torch.ones(A))
        self.register_buffer("viapoint_loc", torch.zeros(A))
        self.register_buffer("viapoint_scale", torch.ones(A))
        # The preprocessor's scale of the wrench channels (std + eps): physical augmentation -> model units.
        self.register_buffer("wrench_scale", torch.ones(schema.WRENCH_DIM))
        if F_:  # per-exploration-step standardisation of the geometry features (fit_feature_stats)
            self.register_buffer("feature_loc", torch.zeros(config.max_exploration_steps, F_))
            self.register_buffer("feature_scale", torch.ones(config.max_exploration_steps, F_))
        self._planner = (
            GreedyTransformerPlanner(self.decoder, self.head)
            if isinstance(self.decoder, TransformerDecoder)
            else None
        )

    def to_unit(self, p: Tensor) -> Tensor:
        return (p - self.viapoint_loc) / self.viapoint_scale  # (..., A)

    def from_unit(self, u: Tensor) -> Tensor:
        return u * self.viapoint_scale + self.viapoint_loc  # (..., A)

    def encode(self, obs: Tensor, act: Tensor) -> Tensor:
        """Online beliefs z_1..z_T (B, T, Z) of exploration (o_t, a_t), obs standardised, act physical."""
        raw = obs  # (B, T, O) the wrench not referenced: what the geometry features are fitted on
        if self.config.wrench_reference == "start":  # see Seq2SeqConfig.wrench_reference
            w = obs[..., schema.WRENCH_SLICE]  # (B, T, 6)
            w = w - self.start_reference(w, self.config.wrench_reference_frames)  # (B, T, 6) from the start
            obs = torch.cat([w, obs[..., schema.WRENCH_DIM :]], dim=-1)  # (B, T, O)
        parts = [obs]
        if self.config.encoder_features:
            T = obs.shape[1]
            f = pose_features(raw, self.config.encoder_features, self.contact_spec())  # (B, T, F)
            parts.append((f - self.feature_loc[:T]) / self.feature_scale[:T])  # (B, T, F) per step
        tokens = torch.cat([*parts, act / self.action_scale], dim=-1)  # (B, T, O + F + A)
        return self.encoder(tokens)  # (B, T, Z)

    def contact_spec(self) -> ContactSpec:
        """The first touch of "pose_from_contact" (Seq2SeqConfig.contact_threshold), in this model's units."""
        return ContactSpec(
            self.config.contact_threshold, self.config.wrench_reference_frames, self.wrench_scale[:3]
        )

    def estimate(self, z: Tensor) -> Tensor:
        """The hidden-pose estimate (..., 3), standardised, of beliefs z (..., Z): z itself when Z = 3 (Eq. 7
        as in the paper), the oracle head of z when the belief is wider."""
        return z if self.oracle_head is None else self.oracle_head(z)

    @torch.no_grad()
    def fit_feature_stats(self, explore_obs: Tensor, lengths: Tensor, floor: Tensor) -> None:
        """Fix the per-step statistics of the geometry features from training explorations (E, T, O),
        standardised, with their lengths (E,): mean and std over the episodes valid at each step, the std
        floored at `floor` (F,) (standardised units); steps no episode reaches keep (0, 1)."""
        f = pose_features(explore_obs, self.config.encoder_features, self.contact_spec())  # (E, T, F)
        T = f.shape[1]
        valid = (torch.arange(T) < lengths.view(-1, 1)).unsqueeze(-1).to(f.dtype)  # (E, T, 1)
        count = valid.sum(dim=0)  # (T, 1)
        mean = (f * valid).sum(dim=0) / count.clamp(min=1)  # (T, F)
        var = (((f - mean) ** 2) * valid).sum(dim=0) / count.clamp(min=1)  # (T, F)
        seen = count > 0  # (T, 1)
        self.feature_loc.copy_(torch.where(seen, mean, torch.zeros_like(mean)))
        self.feature_scale.copy_(torch.where(seen, var.sqrt().maximum(floor), torch.ones_like(var)))

    @staticmethod
    def start_reference(w: Tensor, k: int) -> Tensor:
        """The wrench's start reference at each step, causally: the mean of readings 0..min(t, k-1).
        (B, T, 6) -> (B, T, 6). Valid steps never see padding (a step t < k averages steps <= t only)."""
        head = w[:, :k]  # (B, k', 6), k' = min(k, T)
        count = torch.arange(1, head.shape[1] + 1, device=w.device, dtype=w.dtype).view(1, -1, 1)
        ref = head.cumsum(dim=1) / count  # (B, k', 6) running mean
        return torch.cat([ref, ref[:, -1:].expand(-1, w.shape[1] - ref.shape[1], -1)], dim=1)  # (B, T, 6)

    def augment(self, obs: Tensor) -> Tensor:
        """Training-time wrench augmentation of exploration observations (B, T, O), standardised: a scale per
        sample (the contact stiffness of another unit, another controller gain), then a bias per sample and
        white noise (Seq2SeqConfig.augment_wrench_*), converted by `wrench_scale`."""
        cfg = self.config
        bias, noise, scale = cfg.augment_wrench_bias, cfg.augment_wrench_noise, cfg.augment_wrench_scale
        if not (self.training and (any(bias) or any(noise) or scale > 0)):
            return obs
        B, T = obs.shape[:2]
        if scale > 0:
            # exp(N(0, sigma)) per sample, about the sample's start reading r (the mean of its first k, taken
            # before any touch): the contact part of the wrench is scaled, the free-space reading (the
            # sensor's offset) is kept. With wrench_reference="start" the encoder sees exactly
            # s * (w_t - ref_t) / std, the referenced wrench scaled; with "absolute", r + s * (w_t - r).
            s = torch.exp(scale * torch.randn(B, 1, 1, device=obs.device))  # (B, 1, 1)
            r = obs[:, : cfg.wrench_reference_frames, :6].mean(dim=1, keepdim=True)  # (B, 1, 6)
            obs = torch.cat([r + s * (obs[..., :6] - r), obs[..., 6:]], dim=-1)  # (B, T, O)
        sigma_b = obs.new_tensor([bias[0]] * 3 + [bias[1]] * 3) / self.wrench_scale  # (6,)
        sigma_n = obs.new_tensor([noise[0]] * 3 + [noise[1]] * 3) / self.wrench_scale  # (6,)
        dw = (
            torch.randn(B, 1, 6, device=obs.device) * sigma_b
            + torch.randn(B, T, 6, device=obs.device) * sigma_n
        )
        return torch.cat([obs[..., :6] + dw, obs[..., 6:]], dim=-1)  # (B, T, O)

    @staticmethod
    def last(z_all: Tensor, lengths: Tensor) -> Tensor:
        """z_T: the latent after the last valid exploration step. (B, T, Z), (B,) -> (B, Z)."""
        index = (lengths - 1).clamp(min=0).view(-1, 1, 1).expand(-1, 1, z_all.shape[-1])  # (B, 1, Z)
        return z_all.gather(1, index).squeeze(1)  # (B, Z)

    def losses(self, ep: EpisodeBatch, hidden: Tensor | None) -> dict[str, Tensor]:
        z_all = self.encode(self.augment(ep.explore_obs), ep.explore_act)  # (B, T, Z) online beliefs z_1..z_T
        z_T = self.last(z_all, ep.explore_lengths)  # (B, Z)
        prev = self.to_unit(ep.skill_prev)  # (B, M, A)
        if self.training and self.config.decoder_input_noise > 0:  # see Seq2SeqConfig.decoder_input_noise
            prev = prev + self.config.decoder_input_noise * torch.randn_like(prev)
        h = self.decoder(z_T, prev)  # (B, M, H)
        dist = self.head(h)  # batch_shape (B, M)
        out = {"nll": masked_nll(dist, self.to_unit(ep.skill_target), ep.skill_mask)}
        # Skill length as a class 1..M_max, from z_T detached: the length must not shape the belief.
        lengths = ep.skill_mask.sum(dim=1)  # (B,)
        out["length"] = F.cross_entropy(self.length_head(z_T.detach()), lengths - 1)
        if hidden is not None and self.config.oracle_all_steps:
            # A departure (option): every online belief is supervised, ||z_t - e||^2 averaged over the valid
            # exploration steps, so the estimate is trained to be right as early as the touches allow.
            err = ((self.estimate(z_all) - hidden.unsqueeze(1)) ** 2).sum(dim=-1)  # (B, T)
            mask = ep.explore_mask.float()  # (B, T)
            out["latent_mse"] = ((err * mask).sum(dim=1) / mask.sum(dim=1).clamp(min=1)).mean()
        elif hidden is not None:
            out["latent_mse"] = ((self.estimate(z_T) - hidden) ** 2).sum(dim=-1).mean()  # Eq. 7 ||z_T - e||^2
        return out

    @torch.no_grad()
    def plan(self, z_T: Tensor, p0: Tensor, sampling: str = "mode") -> tuple[Tensor, Tensor]:
        """Decode via-points autoregressively from z_T (B, Z) and the skill's start target p0 (B, A).

        Returns all M_max via-points (B, M, A), relative to the episode start, and the planned lengths
        (B,), the most likely skill length given z_T. Mode planning with the Transformer in eval mode runs
        `GreedyTransformerPlanner` (same function; at batch 1 its compiled loop takes ~1/7 of the time);
        everything else runs the step-by-step reference loop `plan_stepwise`.
        """
        lengths = self.length_head(z_T).argmax(dim=-1) + 1  # (B,)
        if sampling == "mode" and self._planner is not None and not self.training:
            return self.from_unit(self._planner(z_T, self.to_unit(p0))), lengths
        return self.plan_stepwise(z_T, p0, sampling), lengths

    @torch.no_grad()
    def plan_stepwise(self, z_T: Tensor, p0: Tensor, sampling: str = "mode") -> Tensor:
        """The reference planning loop over `decoder.step` and the mixture head: via-points (B, M, A)."""
        B, M = z_T.shape[0], self.config.max_skill_steps
        prev = self.to_unit(p0)  # (B, A)
        plan = p0.new_zeros(B, M, p0.shape[-1])  # (B, M, A)
        state = self.decoder.start(z_T)
        for t in range(M):
            h = self.decoder.step(prev, state)  # (B, H)
            mean, scale, logits = self.head.params(h)  # (B, K, A), (B, K, A), (B, K)
            if sampling == "mode":
                prev = mode_of_most_likely(mean, logits)  # (B, A)
            else:
                prev = mixture(mean, scale, logits).sample()  # (B, A)
            plan[:, t] = prev
        return self.from_unit(plan)


class Seq2SeqPolicy(ModelCardMixin, PreTrainedPolicy):
    """LeRobot policy: replay an expert exploration, encode it, plan and execute the skill via-points.

    Training: created from a dataset (`make_policy(cfg, ds_meta=...)`, as lerobot-train does), the policy
    reads the dataset's episodes once into an `EpisodeTable` (in memory, not in the checkpoint) and `forward`
    looks up each frame's (exploration, skill) pair by its `episode_index`.

    `select_action` serves B envs stepping together. After `reset()` each env gets an exploration
    trajectory from the bank (actions relative to the start pose), executes it while the policy records
    the (o_t, a_t) it sees, then the policy encodes them, plans the whole skill trajectory once and emits
    it as target displacements. A robot that starts away from the pose the chosen exploration started from
    is first servoed there (`Seq2SeqConfig.homing`); `homing_steps` (B,) says how many steps that took.
    `online_latents` holds z_t after every exploration step (NaN where an env
    was not exploring), `planned_viapoints` / `planned_lengths` the plan, for replays.

    The bank of a policy created from a dataset starts as every episode's exploration; each training
    `forward` marks its batch's episodes as seen (across processes under `accelerate launch`), and a saved
    checkpoint (and `select_action`) keeps only the seen ones: lerobot-train hands the policy the whole
    dataset's metadata, so this is how `--dataset.episodes` and `--dataset.eval_split` reach the bank. A
    policy loaded from a checkpoint (to fine-tune or resume) keeps that checkpoint's bank.

    Every save writes the checkpoint's model card (README.md, lerobot_seq2seq/model_card.py).
    """

    config_class = Seq2SeqConfig
    # No action queue for LeRobot's drop_queued_actions() (0.7): the plan is made once from the exploration
    # and executed; dropping it would need a new exploration, which is reset()'s job.
    _action_queue_attrs: ClassVar[tuple[str, ...]] = ()
    name = "seq2seq"
    card_fields = (
        "backbone", "latent_dim", "dim_model", "n_heads", "n_encoder_layers", "n_decoder_layers",
        "n_components", "max_exploration_steps", "max_skill_steps", "oracle_weight", "oracle_all_steps",
        "wrench_reference", "wrench_reference_frames", "augment_wrench_bias", "augment_wrench_noise",
        "augment_wrench_scale", "encoder_features", "encoder_feature_floor", "plan_sampling",
        "exploration_bank_size",
    )  # fmt: skip
    bank_actions: Tensor
    bank_lengths: Tensor
    bank_start: Tensor
    state_loc: Tensor
    state_scale: Tensor

    def __init__(self, config: Seq2SeqConfig, dataset_meta: Any = None, **kwargs: Any) -> None:
        super().__init__(config)
        config.validate_features()
        self.config: Seq2SeqConfig = config
        self.model = Seq2Seq(config)
        self._table: EpisodeTable | None = None  # training data: never saved
        self._seen: Tensor | None = None  # (E,) bool, bank rows whose episode reached forward in training
        self.remember_dataset(dataset_meta)  # for the model card
        kept = None
        if dataset_meta is not None:
            config.validate_dataset_features(set(dataset_meta.features))
            # The table is standardised once, here, by the preprocessor's own normaliser step built from the
            # statistics lerobot-train gives the preprocessor (the dataset's, `dataset_stats`; fine-tuning
            # too: it overrides the checkpoint's with them): one definition of the normalisation, no
            # per-step cost, and the model stays free of normalisation (house rule: the processor owns it).
            # tests/policy/test_seq2seq.py checks training sees the numbers select_action gets.
            stats = kwargs.get("dataset_stats", getattr(dataset_meta, "stats", None))
            if not stats or schema.OBS_STATE not in stats:
                raise ValueError(
                    f"Seq2SeqPolicy needs the dataset's {schema.OBS_STATE} statistics to standardise its "
                    f"episode table; the metadata of {dataset_meta.root} has none (meta/stats.json): was the "
                    "dataset finalized?"
                )
            # The wrench's scale in the preprocessor (std + eps: physical augmentation -> model units). Only
            # training uses it, so a checkpoint fine-tuned here keeps this dataset's (_keep_own_state_map).
            std = np.asarray(stats[schema.OBS_STATE]["std"], dtype=np.float32).reshape(-1)
            self.model.wrench_scale.copy_(torch.from_numpy(std[: schema.WRENCH_DIM] + 1e-8))
            self._table, kept = EpisodeTable.from_dataset(
                dataset_meta,
                config.max_exploration_steps,
                config.max_skill_steps,
                state_standardizer(config, stats),
            )
        if kept is not None and config.exploration_bank_size == 0:
            config.exploration_bank_size = len(kept.bank_lengths)
            self._seen = torch.zeros(len(kept.bank_lengths), dtype=torch.bool)
        N = max(config.exploration_bank_size, 1)
        self.register_buffer("bank_actions", torch.zeros(N, config.max_exploration_steps, schema.ACTION_DIM))
        self.register_buffer("bank_lengths", torch.zeros(N, dtype=torch.long))
        if kept is not None and self._seen is not None:
            self.bank_actions.copy_(torch.from_numpy(kept.bank_actions))
            self.bank_lengths.copy_(torch.from_numpy(kept.bank_lengths))
            self.model.action_scale.copy_(torch.from_numpy(kept.action_scale))
            self.model.viapoint_loc.copy_(torch.from_numpy(kept.viapoint_loc))
            self.model.viapoint_scale.copy_(torch.from_numpy(kept.viapoint_scale))
        # Where each bank exploration started (m, rad; NaN: a checkpoint from before the bank carried it) and
        # the preprocessor's map back to physical units, raw = standardised * scale + loc (18,), for homing.
        self.register_buffer("bank_start", torch.full((N, schema.POSE_DIM), torch.nan))
        self.register_buffer("state_loc", torch.full((schema.STATE_DIM,), torch.nan))
        self.register_buffer("state_scale", torch.full((schema.STATE_DIM,), torch.nan))
        if kept is not None and self._seen is not None:
            self.bank_start.copy_(torch.from_numpy(kept.bank_start))
        if dataset_meta is not None:
            # The normaliser is affine per channel (mean/std, min/max or identity): two points give it.
            unit = torch.stack([torch.zeros(schema.STATE_DIM), torch.ones(schema.STATE_DIM)])  # (2, O)
            ends = state_standardizer(config, stats)(unit)  # (2, O)
            self.state_scale.copy_(1.0 / (ends[1] - ends[0]))
            self.state_loc.copy_(-ends[0] * self.state_scale)
            # The preprocessor follows this dataset's statistics even when a checkpoint is fine-tuned on it
            # (lerobot-train gives it them), so its map back and the augmentation's wrench scale must too,
            # not the checkpoint's.
            self.register_load_state_dict_pre_hook(self._keep_own_state_map)
            if config.encoder_features and self._table is not None:
                # The floor in standardised units: physical floor / the pose's scale (state_scale).
                pose_scale = self.state_scale[schema.POSE_SLICE]  # (6,)
                pos, rot = config.encoder_feature_floor  # m, rad
                phys = torch.tensor([pos] * 3 + [rot] * 3)  # (6,)
                floor = (phys / pose_scale).repeat(len(config.encoder_features))  # (F,)
                self.model.fit_feature_stats(self._table.explore_obs, self._table.explore_len, floor)
        self._generator = torch.Generator().manual_seed(config.bank_seed)
        # Other members' models whose plans are averaged with this one's (set_ensemble): a tuple, so that they
        # are no submodules (never saved with this checkpoint).
        self.ensemble: tuple[Seq2Seq, ...] = ()
        self.reset()

    def _keep_own_state_map(
        self, module: nn.Module, state_dict: dict[str, Tensor], prefix: str, *_: Any
    ) -> None:
        own = {
            "state_loc": self.state_loc,
            "state_scale": self.state_scale,
            "model.wrench_scale": self.model.wrench_scale,
        }
        for name, value in own.items():
            state_dict[prefix + name] = value.clone()

    def get_optim_params(self) -> Any:
        return self.parameters()

    # ---- training -------------------------------------------------------------------------------------

    def _rows(self, batch: dict[str, Tensor]) -> Tensor:
        """Episode-table rows (B,) of the batch's frames, the table moved to their device once."""
        if self._table is None:
            raise RuntimeError(
                "Seq2SeqPolicy has no episode table: it trains only when created from its training dataset "
                "(lerobot-train, or make_policy(cfg, ds_meta=LeRobotDatasetMetadata(...)))."
            )
        if "episode_index" not in batch:
            raise KeyError(
                f"Seq2SeqPolicy needs 'episode_index' in the batch to find each frame's episode; got "
                f"{sorted(batch)}: pass LeRobotDataset samples through the policy's preprocessor."
            )
        index = batch["episode_index"]
        if self._table.device != index.device:
            self._table = self._table.to(index.device)
        return self._table.rows(index)

    def _mark_seen(self, rows: Tensor) -> None:
        """Mark the bank rows (B,) of a training batch as seen, by every process of a distributed run."""
        if self._seen is None:
            return
        seen = torch.zeros(len(self._seen), dtype=torch.int32, device=rows.device)  # (E,)
        seen[rows] = 1
        if dist.is_available() and dist.is_initialized():  # each process sees its shard of the batches
            dist.all_reduce(seen, op=dist.ReduceOp.MAX)
        self._seen |= seen.bool().to(self._seen.device)

    def _episodes(self, batch: dict[str, Tensor]) -> EpisodeBatch:
        rows = self._rows(batch)
        assert self._table is not None
        return self._table.batch(rows)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Training loss of single-frame samples (the caller's batch is not modified).

        Batch keys: episode_index (B,), the frame's episode in the episode table; for the oracle term
        observation.hidden_state (B, 3), standardised by the preprocessor. Other keys (observation.state,
        action, ...) are not read: the pair comes whole from the table.
        """
        rows = self._rows(batch)
        if self.training:
            self._mark_seen(rows)
        assert self._table is not None
        ep = self._table.batch(rows)
        if self.training and any(self.config.augment_planar):
            ep = self._planar_augmented(ep)
        hidden = None
        if schema.HIDDEN_STATE in batch and self.config.oracle_weight > 0:
            hidden = batch[schema.HIDDEN_STATE].reshape(-1, schema.HIDDEN_DIM)  # (B, 3)
        parts = self.model.losses(ep, hidden)
        loss = parts["nll"] + self.config.length_weight * parts["length"]
        if "latent_mse" in parts:
            loss = loss + self.config.oracle_weight * parts["latent_mse"]  # Eq. 7
        return loss, {k: float(v.detach()) for k, v in parts.items()}

    def _planar_augmented(self, ep: EpisodeBatch, tf: PlanarTransforms | None = None) -> EpisodeBatch:
        """The pairs of `ep`, each under its own planar transform (Seq2SeqConfig.augment_planar, symmetry.py):
        `tf`, or drawn from torch's generator (lerobot-train's --seed). Observations are transformed in
        physical units and standardised again; padding is left as it was."""
        cfg = self.config
        B = ep.explore_obs.shape[0]
        if tf is None:
            rng = np.random.default_rng(int(torch.randint(0, 2**62, (1,))))
            ranges = (cfg.augment_planar[0], cfg.augment_planar[1], cfg.augment_planar[2])
            tf = PlanarTransforms.sample(B, ranges, rng)
        up = (cfg.augment_planar_up[0], cfg.augment_planar_up[1], cfg.augment_planar_up[2])
        dev, dt = ep.explore_obs.device, ep.explore_obs.dtype
        loc, scale = self.state_loc.to(dev), self.state_scale.to(dev)  # (O,), (O,)
        obs = (self._physical(ep.explore_obs)).cpu().double().numpy()  # (B, T, O) physical
        start = obs[:, 0, schema.POSE_SLICE]  # (B, 6) the episode's first EE pose
        # raw = standardised * scale + loc (see __init__), so back: (raw - loc) / scale
        new_obs = (torch.from_numpy(transform_states(obs, tf, up)).to(dev, dt) - loc) / scale  # (B, T, O)
        act = torch.from_numpy(transform_actions(ep.explore_act.cpu().double().numpy(), start, tf, up))
        prev = torch.from_numpy(transform_relative(ep.skill_prev.cpu().double().numpy(), start, tf, up))
        target = torch.from_numpy(transform_relative(ep.skill_target.cpu().double().numpy(), start, tf, up))
        e_mask, s_mask = ep.explore_mask.unsqueeze(-1), ep.skill_mask.unsqueeze(-1)  # (B, T, 1), (B, M, 1)
        return EpisodeBatch(
            explore_obs=torch.where(e_mask, new_obs, ep.explore_obs),
            explore_act=torch.where(e_mask, act.to(dev, dt), ep.explore_act),
            explore_mask=ep.explore_mask,
            skill_prev=torch.where(s_mask, prev.to(dev, dt), ep.skill_prev),
            skill_target=torch.where(s_mask, target.to(dev, dt), ep.skill_target),
            skill_mask=ep.skill_mask,
        )

    # ---- the exploration bank ---------------------------------------------------------------------------

    def exploration_bank(self) -> tuple[Tensor, Tensor, Tensor]:
        """The bank the policy replays and saves: actions (N, T, A), lengths (N,), start poses (N, 6). From
        a dataset: the explorations of the episodes seen in training (all of them before the first training
        step)."""
        if self._seen is None or not bool(self._seen.any()):
            return self.bank_actions, self.bank_lengths, self.bank_start
        keep = self._seen.to(self.bank_actions.device)
        return self.bank_actions[keep], self.bank_lengths[keep], self.bank_start[keep]

    @classmethod
    def from_pretrained(
        cls, pretrained_name_or_path: str | Path, *, config: Any = None, **kwargs: Any
    ) -> Any:
        """PreTrainedPolicy.from_pretrained, after giving the fields a checkpoint's config.json lacks the
        meaning they had when it was saved (configuration_seq2seq.LEGACY_DEFAULTS: a checkpoint of the
        absolute-wrench era stays one)."""
        if config is None:
            from lerobot.configs.policies import PreTrainedConfig

            hub = ("force_download", "resume_download", "proxies", "token", "cache_dir", "local_files_only",
                   "revision")  # fmt: skip
            config = PreTrainedConfig.from_pretrained(
                pretrained_name_or_path, **{k: kwargs[k] for k in hub if k in kwargs}
            )
        saved = _saved_config_keys(pretrained_name_or_path, kwargs)
        if saved is not None:
            restored = restore_legacy_defaults(config, saved)
            if restored:
                logger.info(
                    "%s: config.json has no %s; read as saved: %s",
                    pretrained_name_or_path,
                    ", ".join(restored),
                    ", ".join(f"{k}={getattr(config, k)!r}" for k in restored),
                )
        return super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """LeRobot's save, with the bank compacted to `exploration_bank()` (config and weights alike), and
        the model card. Every process of a distributed run calls it (LeRobot 0.7); the main one writes."""
        if not is_main_process():
            return
        bank_actions, bank_lengths, bank_start = self.exploration_bank()
        config = copy.copy(self.config)
        config.exploration_bank_size = len(bank_lengths)
        config._save_pretrained(save_directory)
        weights = dict(self.state_dict() if state_dict is None else state_dict)
        weights["bank_actions"], weights["bank_lengths"] = bank_actions, bank_lengths
        weights["bank_start"] = bank_start
        weights = {k: v.detach().contiguous() for k, v in weights.items()}
        total = sum(v.numel() * v.element_size() for v in weights.values())
        save_torch_state_dict(weights, str(save_directory), max_shard_size=max(total, 1))
        self.write_model_card(save_directory, config)

    # ---- planning -------------------------------------------------------------------------------------

    def plan_from_exploration(self, obs: Tensor, act: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
        """Encode explorations (B, T, 18) standardised + (B, T, 6) and plan: via-points (B, M, 6), lengths.
        With an ensemble (`set_ensemble`): the mean of every member's via-points and the median length."""
        mask = torch.arange(act.shape[1], device=act.device) < lengths.unsqueeze(1)  # (B, T)
        p0 = (act * mask.unsqueeze(-1)).sum(dim=1)  # (B, A) target at the end of the exploration
        plans, plan_lengths = [], []
        for model in [self.model, *self.ensemble]:
            z_T = model.last(model.encode(obs, act), lengths)  # (B, Z)
            vp, n = model.plan(z_T, p0, self.config.plan_sampling)  # (B, M, A), (B,)
            plans.append(vp)
            plan_lengths.append(n)
        if len(plans) == 1:
            return plans[0], plan_lengths[0]
        mean_plan = torch.stack(plans).mean(dim=0)  # (B, M, A)
        return mean_plan, torch.stack(plan_lengths).median(dim=0).values  # (B,)

    def set_ensemble(self, others: list[Seq2SeqPolicy]) -> None:
        """Plan with the average of this policy's and `others`' plans (the mean of each member's mode, step by
        step; the median planned length), e.g. the three training seeds of one variant: an option measured
        for issue 26 (docs/results.md), not a default. The members must read the same standardised
        observations (trained on the same dataset) and be in eval mode; this policy's bank and execution are
        used. `[]` removes the ensemble."""
        for other in others:
            if not (
                torch.allclose(other.state_loc, self.state_loc, equal_nan=True)
                and torch.allclose(other.state_scale, self.state_scale, equal_nan=True)
            ):
                raise ValueError(
                    "set_ensemble: a member standardises observation.state differently (another training "
                    "dataset's statistics): ensemble only policies trained on the same dataset."
                )
        self.ensemble = tuple(o.model for o in others)

    @torch.no_grad()
    def plan_episodes(self, batch: dict[str, Tensor]) -> Tensor:
        """Skill actions (B, M, 6) planned from the recorded exploration of each training frame's episode (the
        episode table, as in forward): what the policy would execute after that exploration."""
        ep = self._episodes(batch)
        viapoints, lengths = self.plan_from_exploration(ep.explore_obs, ep.explore_act, ep.explore_lengths)
        p0 = ep.explore_act.sum(dim=1, keepdim=True)  # (B, 1, A)
        actions = torch.diff(viapoints, dim=1, prepend=p0)  # (B, M, A)
        valid = torch.arange(actions.shape[1], device=actions.device) < lengths.unsqueeze(1)  # (B, M)
        return actions * valid.unsqueeze(-1)

    # ---- execution --------------------------------------------------------------------------------------

    def chunk_inference_spec(self) -> ChunkPolicySpec:
        """LeRobot 0.7's chunk-serving contract (lerobot-policy-server's runner): chunks of one action, each
        from the current observation, with per-episode state kept between calls (`retains_session_state`)
        and cleared by `reset()`. A chunk of one because the exploration must see every observation it
        causes before the plan is made from them; the plan is then made once, at the end of the exploration,
        and executed one step per call (`predict_action_chunk`)."""
        return ChunkPolicySpec(prediction_steps=1, execution_steps=1, retains_session_state=True)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """The next action of the episode as a chunk of one (B, 1, 6): `select_action` on the current
        observation (the contract of `chunk_inference_spec`). The plan of a training frame's episode is
        `plan_episodes`."""
        return self.select_action(batch).unsqueeze(1)  # (B, 1, A)

    def reset(self) -> None:
        """Forget the envs' progress; the next select_action picks a new exploration for each env."""
        self._state: dict[str, Any] | None = None
        self.online_latents: list[Tensor] = []
        self.planned_viapoints: Tensor | None = None
        self.planned_lengths: Tensor | None = None
        self.homing_steps: Tensor | None = None

    def can_home(self) -> bool:
        """Whether this policy knows where its explorations started (checkpoints from before the bank carried
        its start poses do not) and how to read physical poses: homing needs both."""
        _, _, start = self.exploration_bank()
        return bool(torch.isfinite(start).all()) and bool(torch.isfinite(self.state_scale).all())

    def _physical(self, obs: Tensor) -> Tensor:
        """Standardised observations (B, O) back in physical units (N, N m, m, rad, m/s, rad/s)."""
        return obs * self.state_scale.to(obs.device) + self.state_loc.to(obs.device)

    def _start(self, B: int, obs: Tensor) -> dict[str, Any]:
        if self.config.exploration_bank_size == 0:
            raise RuntimeError(
                "Seq2SeqPolicy has an empty exploration bank: it was created without a training dataset. "
                "Train it with lerobot-train (the bank is read from --dataset.root) or load a checkpoint."
            )
        bank_actions, bank_lengths, bank_start = self.exploration_bank()
        choice = torch.randint(0, len(bank_lengths), (B,), generator=self._generator)
        cfg, A, device = self.config, schema.ACTION_DIM, obs.device
        homing = cfg.homing and self.can_home()
        raw = self._physical(obs)  # (B, O)
        return {
            "step": 0,
            "choice": choice.to(device),  # (B,)
            "bank": bank_actions.to(device),  # (N, T, A)
            "lengths": bank_lengths[choice.to(bank_lengths.device)].to(device),  # (B,)
            "obs": torch.zeros(B, cfg.max_exploration_steps, schema.STATE_DIM, device=device),  # (B, T, O)
            "act": torch.zeros(B, cfg.max_exploration_steps, A, device=device),  # (B, T, A)
            "target": torch.zeros(B, A, device=device),  # (B, A) controller target, from the start pose
            "plan": torch.zeros(B, cfg.max_skill_steps, A, device=device),  # (B, M, A)
            "plan_len": torch.zeros(B, dtype=torch.long, device=device),  # (B,)
            # The step each env's exploration begins at: 0, or once homing has arrived (unknown: a step
            # beyond any episode).
            "explore_from": torch.full((B,), 1 << 30 if homing else 0, dtype=torch.long, device=device),
            "home": bank_start[choice.to(bank_start.device)].to(device),  # (B, 6) where the exploration began
            "home_target": raw[:, schema.POSE_SLICE].clone(),  # (B, 6) controller target while homing
        }

    def _home(self, s: dict[str, Any], obs: Tensor, k: int) -> Tensor:
        """One homing step (B, A): towards each homing env's start pose, zero for the others; marks the envs
        that have arrived (pose within homing_tolerance; at rest too once homing has moved the robot: one
        that starts there is not homed) or run out of max_homing_steps."""
        cfg, device = self.config, obs.device
        homing = s["explore_from"] > k  # (B,)
        raw = self._physical(obs)  # (B, O)
        err = raw[:, schema.POSE_SLICE] - s["home"]  # (B, 6)
        vel = raw[:, schema.VELOCITY_SLICE]  # (B, 6)
        (tol_p, tol_r), (tol_v, tol_w) = cfg.homing_tolerance, cfg.homing_speed_tolerance
        there = (err[:, :3].norm(dim=-1) <= tol_p) & (err[:, 3:].norm(dim=-1) <= tol_r)  # (B,)
        still = (vel[:, :3].norm(dim=-1) <= tol_v) & (vel[:, 3:].norm(dim=-1) <= tol_w)  # (B,)
        arrived = there & (still | (k == 0))  # (B,)
        done = homing & (arrived | (k >= cfg.max_homing_steps))
        s["explore_from"] = torch.where(done, k, s["explore_from"])
        homing = homing & ~done
        bound = torch.tensor(cfg.max_action_step, device=device)  # (A,)
        step = torch.clamp(s["home"] - s["home_target"], -bound, bound)  # (B, A) never beyond the env's bound
        step = torch.where(homing.unsqueeze(-1), step, torch.zeros_like(step))
        s["home_target"] = s["home_target"] + step
        return step

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """One action (B, 6) per env from observation.state (B, 18) (standardised by the preprocessor)."""
        obs = batch[schema.OBS_STATE]
        check_state_batch(obs)
        B, device = obs.shape[0], obs.device
        if self._state is None:
            self._state = self._start(B, obs)
        s, cfg = self._state, self.config
        if s["obs"].shape[0] != B:
            raise ValueError(f"select_action got {B} envs after reset() started with {s['obs'].shape[0]}.")
        step_k = s["step"]
        home_action = self._home(s, obs, step_k) if bool((s["explore_from"] > step_k).any()) else None
        self.homing_steps = s["explore_from"].clamp(max=step_k + 1)
        k, lengths = step_k - s["explore_from"], s["lengths"]  # (B,) steps since each exploration began
        rows = torch.arange(B, device=device)
        action = torch.zeros(B, schema.ACTION_DIM, device=device)  # (B, A)
        # observation_latency_steps L: the observation received at step k is o_{k-L}; the policy reads the
        # exploration's observations L steps late (beside the actions that caused them) and holds still for
        # L steps after its last exploration action, so the encoder sees what it saw in training.
        lag = cfg.observation_latency_steps
        last = cfg.max_exploration_steps - 1

        exploring = (k >= 0) & (k < lengths)  # (B,) still sending the bank's actions
        if bool(exploring.any()):
            k_bank = k.clamp(0, last)  # (B,)
            bank_act = s["bank"][s["choice"], k_bank]  # (B, A)
            action = torch.where(exploring.unsqueeze(-1), bank_act, action)
            s["act"][rows[exploring], k_bank[exploring]] = bank_act[exploring]

        reading = (k >= lag) & (
            k - lag < lengths
        )  # (B,) the observation received is one of the exploration's
        if bool(reading.any()):
            j = (k - lag).clamp(0, last)  # (B,)
            s["obs"][rows[reading], j[reading]] = obs[reading]
            n = int(j[reading].max()) + 1  # the encoder is causal: z at j only sees steps up to j
            z = self.model.encode(s["obs"][:, :n], s["act"][:, :n])[rows, j.clamp(max=n - 1)]  # (B, Z)
            self.online_latents.append(torch.where(reading.unsqueeze(-1), z, torch.nan))

        starting = k == lengths + lag  # (B,) these envs just finished exploring: plan now, once
        if bool(starting.any()):
            viapoints, plan_len = self.plan_from_exploration(
                s["obs"][starting], s["act"][starting], lengths[starting]
            )  # (b, M, A), (b,)
            s["plan"][starting], s["plan_len"][starting] = viapoints, plan_len
            self.planned_viapoints, self.planned_lengths = s["plan"].clone(), s["plan_len"].clone()

        m = (k - lengths - lag).clamp(min=0)  # (B,) skill step index
        in_skill = (k >= lengths + lag) & (m < s["plan_len"])  # (B,)
        if bool(in_skill.any()):
            goal = s["plan"][rows, m.clamp(max=cfg.max_skill_steps - 1)]  # (B, A)
            bound = torch.tensor(cfg.max_action_step, device=device)  # (A,)
            step = torch.clamp(goal - s["target"], -bound, bound)  # (B, A) never beyond the env's bound
            action = torch.where(in_skill.unsqueeze(-1), step, action)
        s["target"] = s["target"] + action  # relative to where the exploration began
        s["step"] = step_k + 1
        return action if home_action is None else action + home_action


def _saved_config_keys(path: str | Path, hub_kwargs: dict[str, Any]) -> set[str] | None:
    """The keys of the config.json a checkpoint was saved with (a local folder, or a Hub repo through
    huggingface_hub's cache); None when it cannot be read (then nothing is restored)."""
    local = Path(path) / "config.json"
    try:
        if local.is_file():
            return set(json.loads(local.read_text()))
        from huggingface_hub import hf_hub_download

        keep = ("force_download", "proxies", "token", "cache_dir", "local_files_only", "revision")
        found = {k: hub_kwargs[k] for k in keep if k in hub_kwargs}
        file = hf_hub_download(str(path), "config.json", **found)
        return set(json.loads(Path(file).read_text()))
    except (OSError, ValueError):  # the hub's errors are both; LeRobot read the config itself already
        return None

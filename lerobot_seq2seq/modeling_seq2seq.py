"""Seq2Seq imitation learning (Yang et al., ICRA 2023): explore, encode a belief, decode skill via-points.

Letters: B batch (envs), W window length, T exploration steps, M skill steps, O observation size (18),
A action / via-point size (6), Z latent size, K mixture components, H model width.

`Seq2Seq` is the tensor code (encoder Eq. 4, MDN decoder Eq. 5, losses Eq. 6-7); `Seq2SeqPolicy` is the
LeRobot wrapper that owns the exploration bank, the per-env execution state and the loss bookkeeping.

Departures from the paper, all flagged where they happen:
- via-points are the controller's target poses relative to the episode start, integrated from the actions;
  they are standardised with statistics fixed from the training data when the policy is created (the
  processor cannot do it: via-points are not a dataset column);
- the skill length M is predicted from z_T (a classifier over 1..max_skill_steps), so it need not be fixed;
- Eq. 6's sum over steps is averaged over valid steps.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from dataset_tools import schema

from .backbones import TransformerDecoder, make_backbones
from .configuration_seq2seq import Seq2SeqConfig, check_state_batch
from .episodes import EpisodeBatch, read_training_episodes, split_context, split_windows
from .mdn import MixtureDensityHead, masked_nll, mixture, mode_of_most_likely
from .planner import GreedyTransformerPlanner


class Seq2Seq(nn.Module):
    """Encoder-decoder with a mixture-density head over standardised via-points."""

    action_scale: Tensor
    viapoint_loc: Tensor
    viapoint_scale: Tensor

    def __init__(self, config: Seq2SeqConfig) -> None:
        super().__init__()
        self.config = config
        A = schema.ACTION_DIM
        self.encoder, self.decoder = make_backbones(schema.STATE_DIM + A, A, config)
        self.head = MixtureDensityHead(config.dim_model, A, config.n_components, config.min_std)
        # M, the skill length, predicted from the belief (a departure: the paper does not say how M is set).
        self.length_head = nn.Sequential(
            nn.Linear(config.latent_dim, config.dim_model),
            nn.GELU(),
            nn.Linear(config.dim_model, config.max_skill_steps),
        )
        # Fixed from the training data at creation, saved with the checkpoint (see module docstring).
        self.register_buffer("action_scale", torch.ones(A))
        self.register_buffer("viapoint_loc", torch.zeros(A))
        self.register_buffer("viapoint_scale", torch.ones(A))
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
        tokens = torch.cat([obs, act / self.action_scale], dim=-1)  # (B, T, O + A)
        return self.encoder(tokens)  # (B, T, Z)

    @staticmethod
    def last(z_all: Tensor, lengths: Tensor) -> Tensor:
        """z_T: the latent after the last valid exploration step. (B, T, Z), (B,) -> (B, Z)."""
        index = (lengths - 1).clamp(min=0).view(-1, 1, 1).expand(-1, 1, z_all.shape[-1])  # (B, 1, Z)
        return z_all.gather(1, index).squeeze(1)  # (B, Z)

    def losses(self, ep: EpisodeBatch, hidden: Tensor | None) -> dict[str, Tensor]:
        z_T = self.last(self.encode(ep.explore_obs, ep.explore_act), ep.explore_lengths)  # (B, Z)
        prev = self.to_unit(ep.skill_prev)  # (B, M, A)
        if self.training and self.config.decoder_input_noise > 0:  # see Seq2SeqConfig.decoder_input_noise
            prev = prev + self.config.decoder_input_noise * torch.randn_like(prev)
        h = self.decoder(z_T, prev)  # (B, M, H)
        dist = self.head(h)  # batch_shape (B, M)
        out = {"nll": masked_nll(dist, self.to_unit(ep.skill_target), ep.skill_mask)}
        # Skill length as a class 1..M_max, from z_T detached: the length must not shape the belief.
        lengths = ep.skill_mask.sum(dim=1)  # (B,)
        out["length"] = F.cross_entropy(self.length_head(z_T.detach()), lengths - 1)
        if hidden is not None:
            out["latent_mse"] = ((z_T - hidden) ** 2).sum(dim=-1).mean()  # Eq. 7's ||z_T - e||^2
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


class Seq2SeqPolicy(PreTrainedPolicy):
    """LeRobot policy: replay an expert exploration, encode it, plan and execute the skill via-points.

    `select_action` serves B envs stepping together. After `reset()` each env gets an exploration
    trajectory from the bank (actions relative to the start pose), executes it while the policy records
    the (o_t, a_t) it sees, then the policy encodes them, plans the whole skill trajectory once and emits
    it as target displacements. `online_latents` holds z_t after every exploration step (NaN where an env
    was not exploring), `planned_viapoints` / `planned_lengths` the plan, for replays.
    """

    config_class = Seq2SeqConfig
    name = "seq2seq"
    bank_actions: Tensor
    bank_lengths: Tensor

    def __init__(self, config: Seq2SeqConfig, dataset_meta: Any = None, **kwargs: Any) -> None:
        super().__init__(config)
        config.validate_features()
        self.config: Seq2SeqConfig = config
        self.model = Seq2Seq(config)
        episodes = None
        if dataset_meta is not None and config.exploration_bank_size == 0:
            config.validate_dataset_features(set(dataset_meta.features))
            episodes = read_training_episodes(
                dataset_meta.root,
                config.max_exploration_steps,
                config.max_skill_steps,
                min_frames=config.drop_n_last_frames + 1,
            )
            config.exploration_bank_size = len(episodes.bank_lengths)
        N = max(config.exploration_bank_size, 1)
        self.register_buffer("bank_actions", torch.zeros(N, config.max_exploration_steps, schema.ACTION_DIM))
        self.register_buffer("bank_lengths", torch.zeros(N, dtype=torch.long))
        if episodes is not None:
            self.bank_actions.copy_(torch.from_numpy(episodes.bank_actions))
            self.bank_lengths.copy_(torch.from_numpy(episodes.bank_lengths))
            self.model.action_scale.copy_(torch.from_numpy(episodes.action_scale))
            self.model.viapoint_loc.copy_(torch.from_numpy(episodes.viapoint_loc))
            self.model.viapoint_scale.copy_(torch.from_numpy(episodes.viapoint_scale))
        self._generator = torch.Generator().manual_seed(config.bank_seed)
        self.reset()

    def get_optim_params(self) -> Any:
        return self.parameters()

    # ---- training -------------------------------------------------------------------------------------

    def _episodes(self, batch: dict[str, Tensor]) -> EpisodeBatch:
        cfg = self.config
        if cfg.episode_context:
            if schema.CONTEXT not in batch:
                raise KeyError(
                    f"Seq2SeqPolicy (episode_context=true) needs '{schema.CONTEXT}' in the batch; got "
                    f"{sorted(batch)}. Train on a dataset that has it (`seq2seq-dataset add-context`), or "
                    "set episode_context=false to train on whole-episode windows."
                )
            context = batch[schema.CONTEXT]
            if context.dim() != 2:
                raise ValueError(
                    f"{schema.CONTEXT} has shape {tuple(context.shape)}, expected (B, L * "
                    f"{schema.CONTEXT_CHANNELS}): one frame per sample. Were delta timestamps applied? "
                    "With episode_context the policy reads no window (observation_delta_indices is None)."
                )
            return split_context(context, cfg.max_exploration_steps, cfg.max_skill_steps)
        missing = [k for k in (schema.OBS_STATE, schema.ACTION, schema.PHASE) if k not in batch]
        if missing:
            raise KeyError(f"Seq2SeqPolicy needs the batch keys {missing}; got {sorted(batch)}.")
        state, W = batch[schema.OBS_STATE], len(cfg.observation_delta_indices or ())
        if state.dim() != 3 or state.shape[1] != W:
            raise ValueError(
                f"observation.state has shape {tuple(state.shape)}, expected (B, {W}, {schema.STATE_DIM}): "
                "a window from the policy's delta indices. Were the delta timestamps applied "
                "(LeRobotDataset(..., delta_timestamps=...))?"
            )
        is_pad = batch.get(f"{schema.OBS_STATE}_is_pad")
        if is_pad is None:
            is_pad = torch.zeros(state.shape[:2], dtype=torch.bool, device=state.device)
        return split_windows(
            state, batch[schema.ACTION], batch[schema.PHASE], is_pad,
            cfg.max_exploration_steps, cfg.max_skill_steps,
        )  # fmt: skip

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Training loss on episode windows (the caller's batch is not modified).

        Batch keys with episode_context (default): observation.context (B, L * 26), its state part
        standardised by the processor, and for the oracle term observation.hidden_state (B, 3) standardised.
        On the window path (W = len(observation_delta_indices), see configuration_seq2seq):
        observation.state (B, W, 18) standardised, action (B, W, 6) physical, observation.phase (B, W, 1),
        observation.state_is_pad (B, W) and observation.hidden_state (B, W, 3).
        """
        ep = self._episodes(batch)
        hidden = None
        if schema.HIDDEN_STATE in batch and self.config.oracle_weight > 0:
            hidden = batch[schema.HIDDEN_STATE]
            if hidden.dim() == 3:  # a window: read the anchor frame, always a real one
                hidden = hidden[:, self.config.anchor_index]  # (B, 3)
        parts = self.model.losses(ep, hidden)
        loss = parts["nll"] + self.config.length_weight * parts["length"]
        if "latent_mse" in parts:
            loss = loss + self.config.oracle_weight * parts["latent_mse"]  # Eq. 7
        return loss, {k: float(v.detach()) for k, v in parts.items()}

    # ---- planning -------------------------------------------------------------------------------------

    def plan_from_exploration(self, obs: Tensor, act: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
        """Encode explorations (B, T, 18) standardised + (B, T, 6) and plan: via-points (B, M, 6), lengths."""
        z_T = self.model.last(self.model.encode(obs, act), lengths)  # (B, Z)
        mask = torch.arange(act.shape[1], device=act.device) < lengths.unsqueeze(1)  # (B, T)
        p0 = (act * mask.unsqueeze(-1)).sum(dim=1)  # (B, A) target at the end of the exploration
        return self.model.plan(z_T, p0, self.config.plan_sampling)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """Skill actions (B, M, 6) planned from the exploration part of episode windows (as in forward)."""
        ep = self._episodes(batch)
        viapoints, lengths = self.plan_from_exploration(ep.explore_obs, ep.explore_act, ep.explore_lengths)
        p0 = ep.explore_act.sum(dim=1, keepdim=True)  # (B, 1, A)
        actions = torch.diff(viapoints, dim=1, prepend=p0)  # (B, M, A)
        valid = torch.arange(actions.shape[1], device=actions.device) < lengths.unsqueeze(1)  # (B, M)
        return actions * valid.unsqueeze(-1)

    # ---- execution --------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the envs' progress; the next select_action picks a new exploration for each env."""
        self._state: dict[str, Any] | None = None
        self.online_latents: list[Tensor] = []
        self.planned_viapoints: Tensor | None = None
        self.planned_lengths: Tensor | None = None

    def _start(self, B: int, device: torch.device) -> dict[str, Any]:
        if self.config.exploration_bank_size == 0:
            raise RuntimeError(
                "Seq2SeqPolicy has an empty exploration bank: it was created without a training dataset. "
                "Train it with lerobot-train (the bank is read from --dataset.root) or load a checkpoint."
            )
        choice = torch.randint(0, self.config.exploration_bank_size, (B,), generator=self._generator)
        cfg, A = self.config, schema.ACTION_DIM
        return {
            "step": 0,
            "choice": choice.to(device),  # (B,)
            "lengths": self.bank_lengths[choice.to(self.bank_lengths.device)].to(device),  # (B,)
            "obs": torch.zeros(B, cfg.max_exploration_steps, schema.STATE_DIM, device=device),  # (B, T, O)
            "act": torch.zeros(B, cfg.max_exploration_steps, A, device=device),  # (B, T, A)
            "target": torch.zeros(B, A, device=device),  # (B, A) controller target, from the start pose
            "plan": torch.zeros(B, cfg.max_skill_steps, A, device=device),  # (B, M, A)
            "plan_len": torch.zeros(B, dtype=torch.long, device=device),  # (B,)
        }

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """One action (B, 6) per env from observation.state (B, 18) (standardised by the preprocessor)."""
        obs = batch[schema.OBS_STATE]
        check_state_batch(obs)
        B, device = obs.shape[0], obs.device
        if self._state is None:
            self._state = self._start(B, device)
        s, cfg = self._state, self.config
        if s["obs"].shape[0] != B:
            raise ValueError(f"select_action got {B} envs after reset() started with {s['obs'].shape[0]}.")
        k, lengths = s["step"], s["lengths"]
        action = torch.zeros(B, schema.ACTION_DIM, device=device)  # (B, A)

        exploring = k < lengths  # (B,)
        if bool(exploring.any()):
            k_bank = min(k, cfg.max_exploration_steps - 1)
            bank_act = self.bank_actions[s["choice"], k_bank].to(device)  # (B, A)
            action = torch.where(exploring.unsqueeze(-1), bank_act, action)
            s["obs"][exploring, k_bank] = obs[exploring]
            s["act"][exploring, k_bank] = bank_act[exploring]
            z = self.model.encode(s["obs"][:, : k_bank + 1], s["act"][:, : k_bank + 1])[:, -1]  # (B, Z)
            self.online_latents.append(torch.where(exploring.unsqueeze(-1), z, torch.nan))

        starting = k == lengths  # (B,) these envs just finished exploring: plan now, once
        if bool(starting.any()):
            viapoints, plan_len = self.plan_from_exploration(
                s["obs"][starting], s["act"][starting], lengths[starting]
            )  # (b, M, A), (b,)
            s["plan"][starting], s["plan_len"][starting] = viapoints, plan_len
            self.planned_viapoints, self.planned_lengths = s["plan"].clone(), s["plan_len"].clone()

        m = (k - lengths).clamp(min=0)  # (B,) skill step index
        in_skill = (k >= lengths) & (m < s["plan_len"])  # (B,)
        if bool(in_skill.any()):
            goal = s["plan"][torch.arange(B, device=device), m.clamp(max=cfg.max_skill_steps - 1)]  # (B, A)
            bound = torch.tensor(cfg.max_action_step, device=device)  # (A,)
            step = torch.clamp(goal - s["target"], -bound, bound)  # (B, A) never beyond the env's bound
            action = torch.where(in_skill.unsqueeze(-1), step, action)
        s["target"] = s["target"] + action
        s["step"] = k + 1
        return action

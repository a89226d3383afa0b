"""Encoder and decoder backbones: causal Transformer (the paper's Seq2Seq) and LSTM (Seq2Seq-LSTM).

Letters: B batch, T exploration steps, M skill steps, C input channels of an exploration token
(18 observation + 6 action), Z latent size, P via-point size (6), H model width.

Both encoders are causal, so the latent read at step t only depends on (o_1, a_1) .. (o_t, a_t): one pass
gives the online belief z_t after every exploration step (the paper's Fig. 8b) and z_T at the end.
Sequences are right-padded, so causality also keeps padded steps out of every valid output.
Both decoders are autoregressive over via-points (Eq. 5: P(p_t | z_T, tau_{t-1})) and offer a step
function with a cache for planning.
"""

from __future__ import annotations

from typing import Any

import einops
import torch
import torch.nn.functional as F
from torch import Tensor, nn

KVCache = list[tuple[Tensor, Tensor]]


class CausalSelfAttention(nn.Module):
    def __init__(self, dim: int, n_heads: int, dropout: float) -> None:
        super().__init__()
        self.n_heads, self.dropout = n_heads, dropout
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.resid_drop = nn.Dropout(dropout)

    def forward(
        self, x: Tensor, cache: tuple[Tensor, Tensor] | None = None
    ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        q, k, v = einops.rearrange(self.qkv(x), "b t (s h e) -> s b h t e", s=3, h=self.n_heads)
        if cache is not None:  # planning: x holds the new step(s) only, keys/values of the past are cached
            k = torch.cat([cache[0], k], dim=2)  # (B, h, T_past + T, e)
            v = torch.cat([cache[1], v], dim=2)
        y = F.scaled_dot_product_attention(
            q, k, v, is_causal=cache is None, dropout_p=self.dropout if self.training else 0.0
        )  # (B, h, T, e)
        y = einops.rearrange(y, "b h t e -> b t (h e)")  # (B, T, H)
        return self.resid_drop(self.proj(y)), (k, v)


class Block(nn.Module):
    """Pre-norm Transformer block (nanoGPT)."""

    def __init__(self, dim: int, n_heads: int, dim_feedforward: int, dropout: float) -> None:
        super().__init__()
        self.ln1, self.ln2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = CausalSelfAttention(dim, n_heads, dropout)
        self.mlp = nn.Sequential(
            nn.Linear(dim, dim_feedforward), nn.GELU(), nn.Linear(dim_feedforward, dim), nn.Dropout(dropout)
        )

    def forward(
        self, x: Tensor, cache: tuple[Tensor, Tensor] | None = None
    ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        y, new_cache = self.attn(self.ln1(x), cache)
        x = x + y
        return x + self.mlp(self.ln2(x)), new_cache


class CausalTransformer(nn.Module):
    """A stack of causal blocks over already-embedded tokens (B, T, H), with learned positions."""

    def __init__(
        self, dim: int, n_heads: int, n_layers: int, dim_feedforward: int, dropout: float, max_len: int
    ) -> None:
        super().__init__()
        self.pos = nn.Embedding(max_len, dim)
        self.blocks = nn.ModuleList(Block(dim, n_heads, dim_feedforward, dropout) for _ in range(n_layers))
        self.ln_f = nn.LayerNorm(dim)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, cache: KVCache | None = None, start: int = 0) -> tuple[Tensor, KVCache]:
        positions = torch.arange(start, start + x.shape[1], device=x.device)  # (T,)
        x = self.drop(x + self.pos(positions))  # (B, T, H)
        new_cache: KVCache = []
        for i, block in enumerate(self.blocks):
            x, layer_cache = block(x, None if cache is None else cache[i])
            new_cache.append(layer_cache)
        return self.ln_f(x), new_cache


class TransformerEncoder(nn.Module):
    """Enc(T_e) (Eq. 4): exploration tokens (B, T, C) -> latents z_1..z_T (B, T, Z)."""

    def __init__(self, dim_in: int, latent_dim: int, cfg: Any) -> None:
        super().__init__()
        self.embed = nn.Linear(dim_in, cfg.dim_model)
        self.body = CausalTransformer(
            cfg.dim_model, cfg.n_heads, cfg.n_encoder_layers, cfg.dim_feedforward, cfg.dropout,
            cfg.max_exploration_steps,
        )  # fmt: skip
        self.to_latent = nn.Linear(cfg.dim_model, latent_dim)

    def forward(self, tokens: Tensor) -> Tensor:
        h, _ = self.body(self.embed(tokens))  # (B, T, H)
        return self.to_latent(h)  # (B, T, Z)


class TransformerDecoder(nn.Module):
    """Autoregressive via-point decoder: z_T (B, Z) and p_0..p_{M-1} (B, M, P) -> features (B, M, H).

    z_T conditions every step (added to each token); it is the decoder's only view of the exploration,
    the paper's bottleneck of size latent_dim.
    """

    def __init__(self, dim_pose: int, latent_dim: int, cfg: Any) -> None:
        super().__init__()
        self.embed_pose = nn.Linear(dim_pose, cfg.dim_model)
        self.embed_latent = nn.Linear(latent_dim, cfg.dim_model)
        self.body = CausalTransformer(
            cfg.dim_model, cfg.n_heads, cfg.n_decoder_layers, cfg.dim_feedforward, cfg.dropout,
            cfg.max_skill_steps,
        )  # fmt: skip

    def forward(self, z: Tensor, prev_poses: Tensor) -> Tensor:
        tokens = self.embed_pose(prev_poses) + self.embed_latent(z).unsqueeze(1)  # (B, M, H)
        h, _ = self.body(tokens)
        return h  # (B, M, H)

    def step(self, z: Tensor, prev_pose: Tensor, state: Any, t: int) -> tuple[Tensor, Any]:
        """One planning step: z (B, Z), p_{t} (B, P), cache of steps < t -> features (B, H), cache."""
        token = (self.embed_pose(prev_pose) + self.embed_latent(z)).unsqueeze(1)  # (B, 1, H)
        h, cache = self.body(token, cache=state, start=t)
        return h[:, 0], cache  # (B, H)


class LSTMEncoder(nn.Module):
    """Enc(T_e) with an LSTM (Seq2Seq-LSTM): (B, T, C) -> (B, T, Z)."""

    def __init__(self, dim_in: int, latent_dim: int, cfg: Any) -> None:
        super().__init__()
        self.embed = nn.Linear(dim_in, cfg.dim_model)
        self.lstm = nn.LSTM(cfg.dim_model, cfg.dim_model, cfg.n_encoder_layers, batch_first=True,
                            dropout=cfg.dropout if cfg.n_encoder_layers > 1 else 0.0)  # fmt: skip
        self.to_latent = nn.Linear(cfg.dim_model, latent_dim)

    def forward(self, tokens: Tensor) -> Tensor:
        h, _ = self.lstm(self.embed(tokens))  # (B, T, H)
        return self.to_latent(h)  # (B, T, Z)


class LSTMDecoder(nn.Module):
    """Autoregressive LSTM decoder; z_T sets the initial state and is added to every input.

    The step index is embedded too (as the Transformer's positions are): it lets the stop head tell
    where the skill ends without counting steps in its recurrent state.
    """

    def __init__(self, dim_pose: int, latent_dim: int, cfg: Any) -> None:
        super().__init__()
        self.n_layers, self.dim = cfg.n_decoder_layers, cfg.dim_model
        self.embed_pose = nn.Linear(dim_pose, cfg.dim_model)
        self.embed_latent = nn.Linear(latent_dim, cfg.dim_model)
        self.pos = nn.Embedding(cfg.max_skill_steps, cfg.dim_model)
        self.init_state = nn.Linear(latent_dim, 2 * cfg.n_decoder_layers * cfg.dim_model)
        self.lstm = nn.LSTM(cfg.dim_model, cfg.dim_model, cfg.n_decoder_layers, batch_first=True,
                            dropout=cfg.dropout if cfg.n_decoder_layers > 1 else 0.0)  # fmt: skip

    def _initial(self, z: Tensor) -> tuple[Tensor, Tensor]:
        hc = torch.tanh(self.init_state(z))  # (B, 2 * L * H)
        hc = einops.rearrange(hc, "b (s l h) -> s l b h", s=2, l=self.n_layers)  # (2, L, B, H)
        return hc[0].contiguous(), hc[1].contiguous()

    def forward(self, z: Tensor, prev_poses: Tensor) -> Tensor:
        positions = torch.arange(prev_poses.shape[1], device=z.device)  # (M,)
        tokens = (
            self.embed_pose(prev_poses) + self.embed_latent(z).unsqueeze(1) + self.pos(positions)
        )  # (B, M, H)
        h, _ = self.lstm(tokens, self._initial(z))
        return h  # (B, M, H)

    def step(self, z: Tensor, prev_pose: Tensor, state: Any, t: int) -> tuple[Tensor, Any]:
        position = self.pos.weight[t]  # (H,)
        token = (self.embed_pose(prev_pose) + self.embed_latent(z) + position).unsqueeze(1)  # (B, 1, H)
        h, new_state = self.lstm(token, self._initial(z) if state is None else state)
        return h[:, 0], new_state  # (B, H)


Encoder = TransformerEncoder | LSTMEncoder
Decoder = TransformerDecoder | LSTMDecoder


def make_backbones(dim_in: int, dim_pose: int, cfg: Any) -> tuple[Encoder, Decoder]:
    if cfg.backbone == "transformer":
        return TransformerEncoder(dim_in, cfg.latent_dim, cfg), TransformerDecoder(
            dim_pose, cfg.latent_dim, cfg
        )
    return LSTMEncoder(dim_in, cfg.latent_dim, cfg), LSTMDecoder(dim_pose, cfg.latent_dim, cfg)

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


class KVCache:
    """Keys and values of past decoder steps, preallocated per layer: (B, h, M, e) each.

    Planning writes step t in place instead of concatenating: at batch 1 the decoder is bound by per-op
    overhead, and one op fewer per layer and step matters (bench/bench_policy.py).
    """

    def __init__(
        self, n_layers: int, B: int, n_heads: int, max_len: int, head_dim: int, like: Tensor
    ) -> None:
        self.k = [like.new_zeros(B, n_heads, max_len, head_dim) for _ in range(n_layers)]
        self.v = [like.new_zeros(B, n_heads, max_len, head_dim) for _ in range(n_layers)]
        self.t = 0  # steps stored


class CausalSelfAttention(nn.Module):
    def __init__(self, dim: int, n_heads: int, dropout: float) -> None:
        super().__init__()
        self.n_heads, self.dropout = n_heads, dropout
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.resid_drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, cache: KVCache | None = None, layer: int = 0) -> Tensor:
        q, k, v = einops.rearrange(self.qkv(x), "b t (s h e) -> s b h t e", s=3, h=self.n_heads)
        if cache is None:
            y = F.scaled_dot_product_attention(
                q, k, v, is_causal=True, dropout_p=self.dropout if self.training else 0.0
            )  # (B, h, T, e)
        else:  # planning: x holds the new step(s); attend to everything stored so far (causal by design)
            t0, t1 = cache.t, cache.t + x.shape[1]
            cache.k[layer][:, :, t0:t1] = k
            cache.v[layer][:, :, t0:t1] = v
            y = F.scaled_dot_product_attention(q, cache.k[layer][:, :, :t1], cache.v[layer][:, :, :t1])
        y = einops.rearrange(y, "b h t e -> b t (h e)")  # (B, T, H)
        return self.resid_drop(self.proj(y))


class Block(nn.Module):
    """Pre-norm Transformer block (nanoGPT)."""

    def __init__(self, dim: int, n_heads: int, dim_feedforward: int, dropout: float) -> None:
        super().__init__()
        self.ln1, self.ln2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = CausalSelfAttention(dim, n_heads, dropout)
        self.mlp = nn.Sequential(
            nn.Linear(dim, dim_feedforward), nn.GELU(), nn.Linear(dim_feedforward, dim), nn.Dropout(dropout)
        )

    def forward(self, x: Tensor, cache: KVCache | None = None, layer: int = 0) -> Tensor:
        x = x + self.attn(self.ln1(x), cache, layer)
        return x + self.mlp(self.ln2(x))


class CausalTransformer(nn.Module):
    """A stack of causal blocks over already-embedded tokens (B, T, H), with learned positions."""

    def __init__(
        self, dim: int, n_heads: int, n_layers: int, dim_feedforward: int, dropout: float, max_len: int
    ) -> None:
        super().__init__()
        self.n_heads, self.max_len = n_heads, max_len
        self.pos = nn.Embedding(max_len, dim)
        self.blocks = nn.ModuleList(Block(dim, n_heads, dim_feedforward, dropout) for _ in range(n_layers))
        self.ln_f = nn.LayerNorm(dim)
        self.drop = nn.Dropout(dropout)

    def new_cache(self, like: Tensor) -> KVCache:
        B, H = like.shape[0], self.pos.weight.shape[1]
        return KVCache(len(self.blocks), B, self.n_heads, self.max_len, H // self.n_heads, like)

    def forward(self, x: Tensor, cache: KVCache | None = None) -> Tensor:
        start = 0 if cache is None else cache.t
        x = self.drop(x + self.pos.weight[start : start + x.shape[1]])  # (B, T, H)
        for i, block in enumerate(self.blocks):
            x = block(x, cache, i)
        if cache is not None:
            cache.t += x.shape[1]
        return self.ln_f(x)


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
        h = self.body(self.embed(tokens))  # (B, T, H)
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
        return self.body(tokens)  # (B, M, H)

    def start(self, z: Tensor) -> dict[str, Any]:
        """Planning state for z_T (B, Z): its embedding (computed once) and an empty key/value cache."""
        z_emb = self.embed_latent(z)  # (B, H)
        return {"z": z_emb, "cache": self.body.new_cache(z_emb)}

    def step(self, prev_pose: Tensor, state: dict[str, Any]) -> Tensor:
        """One planning step: p_{t-1} (B, P) -> features (B, H) predicting p_t; advances the cache."""
        token = (self.embed_pose(prev_pose) + state["z"]).unsqueeze(1)  # (B, 1, H)
        return self.body(token, cache=state["cache"])[:, 0]  # (B, H)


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

    def start(self, z: Tensor) -> dict[str, Any]:
        return {"z": self.embed_latent(z), "hc": self._initial(z), "t": 0}

    def step(self, prev_pose: Tensor, state: dict[str, Any]) -> Tensor:
        position = self.pos.weight[state["t"]]  # (H,)
        token = (self.embed_pose(prev_pose) + state["z"] + position).unsqueeze(1)  # (B, 1, H)
        h, state["hc"] = self.lstm(token, state["hc"])
        state["t"] += 1
        return h[:, 0]  # (B, H)


Encoder = TransformerEncoder | LSTMEncoder
Decoder = TransformerDecoder | LSTMDecoder


def make_backbones(dim_in: int, dim_pose: int, cfg: Any) -> tuple[Encoder, Decoder]:
    if cfg.backbone == "transformer":
        return TransformerEncoder(dim_in, cfg.latent_dim, cfg), TransformerDecoder(
            dim_pose, cfg.latent_dim, cfg
        )
    return LSTMEncoder(dim_in, cfg.latent_dim, cfg), LSTMDecoder(dim_pose, cfg.latent_dim, cfg)

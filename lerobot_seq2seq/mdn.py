"""Mixture-density head (the paper's Eq. 5), the robomimic way.

Letters: B batch, M decoder steps, K mixture components, D via-point dimension (6), H hidden size.

Head shapes, declared once: mean (K, D), scale (K, D), logits (K,) per decoder step. The distribution is
Normal -> Independent(., 1) -> MixtureSameFamily(Categorical(logits)), scales softplus(x) + min_std.
Negative log-likelihood values below zero are expected: it is a density, not a probability.
"""

from __future__ import annotations

import einops
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.distributions import Categorical, Independent, MixtureSameFamily, Normal


class MixtureDensityHead(nn.Module):
    """Maps decoder features (..., H) to a K-component diagonal Gaussian mixture over D-vectors."""

    def __init__(self, dim_in: int, dim_out: int, n_components: int, min_std: float) -> None:
        super().__init__()
        self.dim_out, self.n_components, self.min_std = dim_out, n_components, min_std
        self.proj = nn.Linear(dim_in, n_components * (2 * dim_out + 1))

    def params(self, h: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(..., H) -> mean (..., K, D), scale (..., K, D), logits (..., K)."""
        K, D = self.n_components, self.dim_out
        out = self.proj(h)  # (..., K * (2D + 1))
        mean, raw_scale, logits = out.split([K * D, K * D, K], dim=-1)
        mean = einops.rearrange(mean, "... (k d) -> ... k d", k=K)  # (..., K, D)
        scale = F.softplus(einops.rearrange(raw_scale, "... (k d) -> ... k d", k=K)) + self.min_std
        return mean, scale, logits

    def forward(self, h: Tensor) -> MixtureSameFamily:
        mean, scale, logits = self.params(h)
        return mixture(mean, scale, logits)


def mixture(mean: Tensor, scale: Tensor, logits: Tensor) -> MixtureSameFamily:
    """Eq. 5: sum_i w_i N(mu_i, sigma_i^2), diagonal components. batch_shape = mean.shape[:-2]."""
    components = Independent(Normal(loc=mean, scale=scale), 1)
    return MixtureSameFamily(Categorical(logits=logits), components)


def masked_nll(dist: MixtureSameFamily, target: Tensor, mask: Tensor) -> Tensor:
    """Eq. 6 over the valid steps: -sum_t log P(p_t | z_T, tau_{t-1}), averaged per valid step.

    dist has batch_shape (B, M); target (B, M, D); mask (B, M) bool, False on padded steps. Padded targets
    are replaced by the component means before log_prob, so their values cannot leak in (not even NaN).
    Departure from Eq. 6: the sum is divided by the number of valid steps, so the loss scale does not
    depend on the batch's trajectory lengths.
    """
    B, M = mask.shape
    assert dist.batch_shape == (B, M), f"mixture batch_shape {tuple(dist.batch_shape)} != {(B, M)}"
    safe_target = torch.where(mask.unsqueeze(-1), target, dist.component_distribution.mean[..., 0, :])
    log_prob = dist.log_prob(safe_target)  # (B, M)
    return -(log_prob * mask).sum() / mask.sum().clamp(min=1)


def mode_of_most_likely(mean: Tensor, logits: Tensor) -> Tensor:
    """The mean of the highest-weight component, from the head's mean (B, K, D) and logits (B, K): (B, D).

    The paper's planning default. Takes the head's parameters rather than a built mixture: the planner
    calls it at every decoder step, where constructing the distribution would dominate the cost.
    """
    rows = torch.arange(mean.shape[0], device=mean.device)  # (B,)
    return mean[rows, logits.argmax(dim=-1)]  # (B, D)

"""Op-lean greedy planner for the Transformer decoder (`plan_sampling="mode"`), exact to float rounding.

Letters: B batch, M via-points, H model width, h heads, e = H / h, F feed-forward width, K mixture
components, D via-point size (6), L decoder layers.

At batch 1, `Seq2Seq.plan_stepwise` (decoder.step + head.params per via-point) is bound by PyTorch's
per-op overhead, not by arithmetic: about 70 small ops per via-point, a few microseconds each. This planner
computes the same function (tests/policy/test_planner.py holds it to the reference) with 7 + 11 L ops per
via-point (29 at the default L = 2), its caches and views allocated once per batch size:
- weights are re-laid once and cached until a parameter changes (`Tensor._version`, `data_ptr`): every
  LayerNorm's gain and bias folded into the matrix that follows it; the attention scale folded into q;
  GELU's 1/sqrt(2) folded into both MLP matrices, so that gelu(x) W2 = (u + u erf(u)) W2' with
  u = x / sqrt(2); the projection biases appended as a row, so that `addmm(x, [a, 1], [W; b])` is
  residual, projection and bias in one op;
- keys and values are written by `addmm(..., out=cache[t])` straight into time-major caches, and every view
  the loop reads (cache prefixes per step, head slices) is made once per batch size;
- only the head's mean and logit rows are computed: the mode needs no scales.

At batch 1 on CPU in float32 (one env: the common case, and the planning-latency benchmark) the same loop
runs in C by default (`lerobot_seq2seq/_planner.c`, compiled by `pip install -e .`, called once per plan
through ctypes, ~4x faster than the PyTorch loop). It reads the same re-laid weights; results agree to
float32 summation order. The PyTorch loop runs when the extension is not built (one warning),
SEQ2SEQ_NATIVE_PLANNER=0 is set, or B > 1, another device or another dtype is used.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import math
import os
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final, cast

import torch
from torch import Tensor, nn

if TYPE_CHECKING:
    from .backbones import Block, TransformerDecoder
    from .mdn import MixtureDensityHead

ENV_NATIVE: Final = "SEQ2SEQ_NATIVE_PLANNER"  # "0" forces the PyTorch loop
PLANNER_ABI: Final = 1  # S2S_PLANNER_ABI in _planner.c


class NativePlannerWarning(UserWarning):
    pass


@functools.cache
def native_planner() -> Any | None:
    """The compiled `s2s_greedy_plan` (ctypes), or None: not built, or SEQ2SEQ_NATIVE_PLANNER=0."""
    if os.environ.get(ENV_NATIVE, "1") == "0":
        return None
    try:
        module = importlib.import_module("lerobot_seq2seq._planner")
        lib = ctypes.CDLL(str(module.__file__))
        if lib.s2s_planner_abi() != PLANNER_ABI:
            raise ImportError(f"built for planner ABI {lib.s2s_planner_abi()}, expected {PLANNER_ABI}")
    except (ImportError, OSError, AttributeError) as exc:
        warnings.warn(
            f"the compiled planner (lerobot_seq2seq/_planner.c) is not usable ({exc}); planning runs the "
            "PyTorch loop, ~4x slower at batch 1. Build it with `pip install -e .` and a C compiler.",
            NativePlannerWarning,
            stacklevel=3,
        )
        return None
    fn = lib.s2s_greedy_plan
    P = ctypes.c_void_p
    fn.argtypes = [ctypes.c_int] * 7 + [P] * 9
    fn.restype = ctypes.c_int
    return fn


@dataclass
class _Layer:
    eps1: float
    w_qkv: Tensor  # (H, 3H): diag(ln1 gain) W^T, the q columns scaled by 1/sqrt(e)
    b_qkv: Tensor  # (3H,): b + ln1 bias W^T, same scaling
    w_proj: Tensor  # (H + 1, H): [W^T; b]
    eps2: float
    w1: Tensor  # (H, F): diag(ln2 gain) W^T / sqrt(2)
    b1: Tensor
    w2: Tensor  # (F + 1, H): [W^T / sqrt(2); b]


def _fold_layer_norm(ln: nn.LayerNorm, weight: Tensor, bias: Tensor) -> tuple[Tensor, Tensor]:
    """(LN_0(x) g + beta) W^T + b = LN_0(x) (diag(g) W^T) + (beta W^T + b): (in, out), (out,)."""
    return (ln.weight[:, None] * weight.t()).contiguous(), bias + ln.bias @ weight.t()


@dataclass
class _Buffers:
    """Per-batch-size work memory and the views into it that the loop reads."""

    B: int
    c: Tensor  # (M, B, H) token constants: z embedding + pose-embedding bias + position
    qkv_slot: list[list[Tensor]]  # [L][M] (B, 3H) views of the time-major q/k/v caches (M, B, 3H) at t
    q: list[list[Tensor]]  # [L][M] (h, 1, e) at B = 1, else (B, h, 1, e): the query of step t
    k_prefix: list[list[Tensor]]  # [L][M] (h, e, t + 1) at B = 1, else (B, h, e, t + 1): keys up to t
    v_prefix: list[list[Tensor]]  # [L][M] (h, t + 1, e) at B = 1, else (B, h, t + 1, e)
    attn: Tensor  # (B, H + 1), last column 1
    attn_heads: Tensor  # (h, 1, e) at B = 1, else (B, h, 1, e): view of attn[:, :H]
    mlp: Tensor  # (B, F + 1), last column 1
    mlp_hidden: Tensor  # (B, F) view
    head: Tensor  # (B, K D + K)
    means: Tensor  # (B, K, D) view of head
    logits: Tensor  # (B, K) view of head
    plan: Tensor  # (M, B, D)
    plan_slot: list[Tensor]  # [M] (B, 1, D) views of plan


class GreedyTransformerPlanner:
    """Plans via-points with the mean of the most likely component at each step.

    Holds references to the decoder and head (not copies) and is not an nn.Module: it adds nothing to the
    state dict. Dropout is not applied: call it on a model in eval mode (`Seq2Seq.plan` does).
    """

    def __init__(self, decoder: TransformerDecoder, head: MixtureDensityHead) -> None:
        self.decoder, self.head = decoder, head
        self._key: tuple[int, ...] | None = None
        self._layers: list[_Layer] = []
        self._buffers: _Buffers | None = None
        self.native = True  # use the compiled loop when it applies (see the module docstring)

    def _params(self) -> list[nn.Parameter]:
        return [*self.decoder.parameters(), *self.head.parameters()]

    def _relayout(self) -> None:
        body = self.decoder.body
        H = body.pos.weight.shape[1]
        e = H // body.n_heads
        r2 = 1.0 / math.sqrt(2.0)
        self._layers = []
        for block in cast("list[Block]", list(body.blocks)):
            fc1, act, fc2 = (cast(nn.Module, block.mlp[i]) for i in range(3))
            assert isinstance(fc1, nn.Linear) and isinstance(fc2, nn.Linear)
            if not isinstance(act, nn.GELU) or act.approximate != "none":
                raise TypeError(f"GreedyTransformerPlanner expects an exact nn.GELU in the MLP, got {act}")
            qkv = block.attn.qkv
            scale = torch.ones_like(qkv.bias)  # (3H,): q, k, v stacked
            scale[:H] = 1.0 / math.sqrt(e)  # scaled_dot_product_attention's default, on q only
            w_qkv, b_qkv = _fold_layer_norm(block.ln1, qkv.weight * scale[:, None], qkv.bias * scale)
            w1, b1 = _fold_layer_norm(block.ln2, fc1.weight * r2, fc1.bias * r2)
            proj = block.attn.proj
            self._layers.append(
                _Layer(
                    eps1=block.ln1.eps,
                    w_qkv=w_qkv,
                    b_qkv=b_qkv,
                    w_proj=torch.cat([proj.weight.t(), proj.bias[None]]),
                    eps2=block.ln2.eps,
                    w1=w1,
                    b1=b1,
                    w2=torch.cat([(fc2.weight * r2).t(), fc2.bias[None]]),
                )
            )
        K, D = self.head.n_components, self.head.dim_out
        rows = torch.cat([torch.arange(K * D), torch.arange(2 * K * D, 2 * K * D + K)])  # means, logits
        self._w_head, self._b_head = _fold_layer_norm(
            body.ln_f, self.head.proj.weight[rows], self.head.proj.bias[rows]
        )  # (H, K D + K), (K D + K,)
        self._eps_f = body.ln_f.eps
        self._w_pose = self.decoder.embed_pose.weight.t().contiguous()  # (D, H)
        self._buffers = None
        # For the compiled loop: the six arrays of every layer and the LayerNorm epsilons, as addresses.
        arrays = [(ly.w_qkv, ly.b_qkv, ly.w_proj, ly.w1, ly.b1, ly.w2) for ly in self._layers]
        self._native_ok = all(
            t.device.type == "cpu" and t.dtype == torch.float32 and t.is_contiguous()
            for group in arrays
            for t in group
        )
        flat = [t.data_ptr() for group in arrays for t in group]
        self._native_ptrs = (ctypes.c_void_p * len(flat))(*flat)
        eps = [v for ly in self._layers for v in (ly.eps1, ly.eps2)] + [self._eps_f]
        self._native_eps = torch.tensor(eps, dtype=torch.float32)

    def _make_buffers(self, B: int, like: Tensor) -> _Buffers:
        body = self.decoder.body
        M, H = body.max_len, body.pos.weight.shape[1]
        h, e = body.n_heads, H // body.n_heads
        Fw = self._layers[0].w1.shape[1]
        K, D = self.head.n_components, self.head.dim_out
        new = like.new_zeros
        # At B = 1 the head views are 3-D and go to bmm, which reads the strided caches without a copy; at
        # B > 1 (vector envs) they are 4-D (B and h do not merge in the strided cache): matmul copies.
        lead = () if B == 1 else (B,)
        qkv_slot, q, k_prefix, v_prefix = [], [], [], []
        for _ in self._layers:
            cache = new(M, B, 3 * H)  # (M, B, 3H): step t is one contiguous block, written by addmm
            heads = cache.view(M, B, 3, h, e)
            qkv_slot.append([cache[t] for t in range(M)])
            q.append([heads[t, :, 0].unsqueeze(2).view(*lead, h, 1, e) for t in range(M)])
            keys = [heads[: t + 1, :, 1].permute(1, 2, 3, 0) for t in range(M)]  # (B, h, e, t + 1)
            values = [heads[: t + 1, :, 2].permute(1, 2, 0, 3) for t in range(M)]  # (B, h, t + 1, e)
            k_prefix.append([k.view(*lead, h, e, k.shape[-1]) for k in keys])
            v_prefix.append([v.view(*lead, h, v.shape[-2], e) for v in values])
        attn, mlp = new(B, H + 1), new(B, Fw + 1)
        attn[:, H], mlp[:, Fw] = 1.0, 1.0  # the bias rows of w_proj / w2
        head = new(B, K * D + K)
        plan = new(M, B, D)
        return _Buffers(
            B=B, c=new(M, B, H), qkv_slot=qkv_slot, q=q, k_prefix=k_prefix, v_prefix=v_prefix,
            attn=attn, attn_heads=attn[:, :H].unflatten(1, (h, e)).unsqueeze(2).view(*lead, h, 1, e),
            mlp=mlp, mlp_hidden=mlp[:, :Fw],
            head=head, means=head[:, : K * D].unflatten(1, (K, D)), logits=head[:, K * D :],
            plan=plan, plan_slot=[plan[t].unsqueeze(1) for t in range(M)],
        )  # fmt: skip

    def _token_constants(self, z_T: Tensor, out: Tensor | None = None) -> Tensor:
        """What every step's pose token adds to the pose embedding (Eq. 5 conditions each step on z_T):
        z_T's embedding + the pose-embedding bias + the step's position, (M, B, H)."""
        dec, body = self.decoder, self.decoder.body
        z = (dec.embed_latent(z_T) + dec.embed_pose.bias).unsqueeze(0)  # (1, B, H)
        return torch.add(z, body.pos.weight[: body.max_len, None], out=out)  # (M, B, H)

    @torch.inference_mode()
    def __call__(self, z_T: Tensor, prev: Tensor) -> Tensor:
        """z_T (B, Z), the standardised start via-point (B, D) -> standardised via-points (B, M, D)."""
        params = self._params()
        key = tuple(p._version for p in params) + tuple(p.data_ptr() for p in params)  # any change re-lays
        if key != self._key:
            self._relayout()
            self._key = key
        B = z_T.shape[0]
        native = native_planner() if self.native else None
        cpu32 = z_T.device.type == "cpu" and z_T.dtype == prev.dtype == torch.float32
        if native is not None and B == 1 and self._native_ok and cpu32:
            return self._plan_native(native, z_T, prev)
        buf = self._buffers
        if buf is None or buf.B != B or buf.c.device != z_T.device or buf.c.dtype != z_T.dtype:
            buf = self._buffers = self._make_buffers(B, z_T)
        body = self.decoder.body
        M, H = body.max_len, body.pos.weight.shape[1]
        self._token_constants(z_T, out=buf.c)  # (M, B, H)
        norm = torch.native_layer_norm  # no affine: gains and biases are folded into the next matrix
        D = self.head.dim_out
        mm = torch.bmm if B == 1 else torch.matmul  # strided caches go straight to batched GEMM
        index = torch.zeros(B, 1, D, dtype=torch.long, device=z_T.device)  # (B, 1, D)
        for t in range(M):
            x = torch.addmm(buf.c[t], prev, self._w_pose)  # (B, H) pose token
            for i, layer in enumerate(self._layers):
                y = norm(x, (H,), None, None, layer.eps1)[0]  # (B, H)
                torch.addmm(layer.b_qkv, y, layer.w_qkv, out=buf.qkv_slot[i][t])  # (B, 3H) into the cache
                w = torch.softmax(mm(buf.q[i][t], buf.k_prefix[i][t]), dim=-1)  # (B, h, 1, t + 1)
                mm(w, buf.v_prefix[i][t], out=buf.attn_heads)  # (B, h, 1, e)
                x = torch.addmm(x, buf.attn, layer.w_proj)  # x + attn W + b
                u = torch.addmm(layer.b1, norm(x, (H,), None, None, layer.eps2)[0], layer.w1)  # (B, F)
                torch.addcmul(u, u, torch.erf(u), out=buf.mlp_hidden)  # sqrt(2) gelu(x sqrt(2))
                x = torch.addmm(x, buf.mlp, layer.w2)  # x + gelu W2 + b2
            torch.addmm(self._b_head, norm(x, (H,), None, None, self._eps_f)[0], self._w_head, out=buf.head)
            torch.gather(buf.means, 1, index.copy_(buf.logits.argmax(-1).view(B, 1, 1)), out=buf.plan_slot[t])
            prev = buf.plan[t]  # (B, D) mean of the most likely component
        return buf.plan.transpose(0, 1).clone()  # (B, M, D)

    def _plan_native(self, native: Any, z_T: Tensor, prev: Tensor) -> Tensor:
        """The compiled loop at batch 1: (1, Z), (1, D) -> (1, M, D)."""
        body = self.decoder.body
        M, H = body.max_len, body.pos.weight.shape[1]
        K, D, L = self.head.n_components, self.head.dim_out, len(self._layers)
        Fw = self._layers[0].w1.shape[1]
        c = self._token_constants(z_T)[:, 0].contiguous()  # (M, H)
        prev0 = prev.reshape(D).contiguous()
        work = torch.empty(L * M * 3 * H + 3 * H + 2 + Fw + K * D + K + M, dtype=torch.float32)
        plan = torch.empty(M, D, dtype=torch.float32)
        rc = native(
            L, H, body.n_heads, Fw, K, D, M,
            self._native_ptrs, self._native_eps.data_ptr(), self._w_head.data_ptr(),
            self._b_head.data_ptr(), self._w_pose.data_ptr(), c.data_ptr(), prev0.data_ptr(),
            work.data_ptr(), plan.data_ptr(),
        )  # fmt: skip
        if rc != 0:
            raise RuntimeError(f"s2s_greedy_plan failed (code {rc}) for L={L} H={H} heads={body.n_heads}")
        return plan.unsqueeze(0)  # (1, M, D)

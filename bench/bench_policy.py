"""Seq2Seq vs LeRobot ACT on CPU: planning latency and training throughput, in one run.

(1) Planning latency: Seq2Seq encodes a 30-step exploration and decodes M = 50 via-points (batch 1, the
    policy's planner; the step-by-step reference loop is printed beside it) vs ACT's
    `predict_action_chunk` for a 50-step chunk on the same 18-D input (ACT at its default size, the 18-D
    vector given as `observation.state` and `observation.environment_state`, as ACT needs an environment
    state when it has no camera).
(2) Training throughput on a 50-episode dataset at equal batch size: samples/s of LeRobot's dataloader
    alone (what each policy reads: Seq2Seq single frames, its pairs from the episode table; ACT a frame and
    a 50-step action chunk), of the model step alone (forward + backward + AdamW) and of both together
    (loader + step, the way lerobot-train runs them with num_workers=0). Seq2Seq also on a copy of the
    dataset with the legacy per-frame episode copy `observation.context` (how older datasets still train).

Usage: HF_HUB_OFFLINE=1 python bench/bench_policy.py [--batch-size 64] [--act-steps 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets import EpisodeAwareSampler
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from dataset_tools import schema
from lerobot_seq2seq import Seq2SeqConfig, planner
from tests.policy.synthetic import make_episodes, write_dataset


def timeit(fn, repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def act_policy() -> ACTPolicy:
    cfg = ACTConfig(device="cpu", chunk_size=50, n_action_steps=50, pretrained_backbone_weights=None)
    # ACT needs a camera or an environment state, and its inference path also reads observation.state:
    # it gets the same 18-D vector under both keys.
    cfg.input_features = {
        OBS_STATE: PolicyFeature(FeatureType.STATE, (18,)),
        OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (18,)),
    }
    cfg.output_features = {ACTION: PolicyFeature(FeatureType.ACTION, (6,))}
    return ACTPolicy(cfg)


def delta(cfg, fps: int, keys: list[str]) -> dict[str, list[float]] | None:
    """delta_timestamps the way lerobot-train resolves them (None: single frames)."""
    out = {}
    if cfg.observation_delta_indices is not None:
        out = {k: [i / fps for i in cfg.observation_delta_indices] for k in keys}
    if cfg.action_delta_indices is not None:
        out[ACTION] = [i / fps for i in cfg.action_delta_indices]
    return out or None


def loader(ds: LeRobotDataset, batch_size: int) -> torch.utils.data.DataLoader:
    """The way lerobot-train samples: EpisodeAwareSampler."""
    sampler = EpisodeAwareSampler(
        ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"], shuffle=True
    )
    return torch.utils.data.DataLoader(ds, batch_size=batch_size, sampler=sampler, num_workers=0)


def loader_rate(dl: torch.utils.data.DataLoader, batch_size: int, n_batches: int) -> float:
    it = iter(dl)
    next(it)
    t = time.perf_counter()
    for _ in range(n_batches):
        next(it)
    return n_batches * batch_size / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--act-steps", type=int, default=2, help="timed ACT training steps (~5 s each here)")
    ap.add_argument("--seq2seq-steps", type=int, default=10)
    ap.add_argument("--batches", type=int, default=4, help="timed dataloader batches per policy")
    args = ap.parse_args()
    torch.manual_seed(0)
    B = args.batch_size

    # ---- (1) planning latency -------------------------------------------------------------------------
    tmp = Path(tempfile.mkdtemp())
    root = tmp / "door_like"
    write_dataset(root, make_episodes(50, seed=0, T=30, M=36))  # door-sized episodes: 30 + 36 frames, plain
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    cfg = Seq2SeqConfig(device="cpu", max_exploration_steps=30, max_skill_steps=50)
    s2s = make_policy(cfg, ds_meta=meta).eval()
    obs, act = torch.randn(1, 30, 18), torch.randn(1, 30, 6) * 0.01
    lengths = torch.tensor([30])
    act_pol = act_policy().eval()
    x = torch.randn(1, 18)
    batch_act = {OBS_STATE: x, OBS_ENV_STATE: x}
    n_s2s = sum(p.numel() for p in s2s.parameters())
    n_act = sum(p.numel() for p in act_pol.parameters())
    native = "compiled planner" if planner.native_planner() is not None else "PyTorch planner (C not built)"
    print(f"== planning latency (batch 1, CPU, median of 30; seq2seq: {native})")
    print(f"   seq2seq: encode T=30 + decode M=50 ({n_s2s / 1e6:.2f} M params); ACT: predict_action_chunk 50 "
          f"({n_act / 1e6:.2f} M params)")  # fmt: skip
    threads = torch.get_num_threads()

    # A size option beside the default: one decoder layer instead of two (planning cost is per layer).
    s2s_1 = make_policy(
        Seq2SeqConfig(device="cpu", max_exploration_steps=30, max_skill_steps=50, n_decoder_layers=1),
        ds_meta=meta,
    ).eval()

    # The 0.3.0 encoder, without the exploration's geometry features (12 channels fewer; the 0.4.0 default has
    # them, Seq2SeqConfig.encoder_features): issue 26's goal is a plan at most 1.5x the 0.3.0 one.
    s2s_plain = make_policy(
        Seq2SeqConfig(device="cpu", max_exploration_steps=30, max_skill_steps=50, encoder_features=[]),
        ds_meta=meta,
    ).eval()

    def stepwise() -> None:  # the reference loop the planner replaces (Seq2Seq.plan_stepwise)
        z_T = s2s.model.last(s2s.model.encode(obs, act), lengths)
        s2s.model.plan_stepwise(z_T, act.sum(dim=1))

    for n_threads in sorted({1, threads}):
        torch.set_num_threads(n_threads)
        with torch.inference_mode():
            t_s2s = timeit(lambda: s2s.plan_from_exploration(obs, act, lengths), repeats=30)
            t_ref = timeit(stepwise, repeats=30)
            t_act = timeit(lambda: act_pol.predict_action_chunk(batch_act), repeats=30)
            t_one = timeit(lambda: s2s_1.plan_from_exploration(obs, act, lengths), repeats=30)
            t_plain = timeit(lambda: s2s_plain.plan_from_exploration(obs, act, lengths), repeats=30)
            s2s.model._planner.native = False  # the same planner's PyTorch loop
            t_torch = timeit(lambda: s2s.plan_from_exploration(obs, act, lengths), repeats=30)
            s2s.model._planner.native = True
        print(f"torch threads {n_threads}: seq2seq {t_s2s * 1e3:7.2f} ms   ACT {t_act * 1e3:7.2f} ms   "
              f"ACT / seq2seq {t_act / t_s2s:5.2f} x   (PyTorch planner loop {t_torch * 1e3:5.2f} ms, "
              f"stepwise loop {t_ref * 1e3:6.2f} ms, 1 decoder layer {t_one * 1e3:5.2f} ms)")  # fmt: skip
        print(f"    the 0.3.0 encoder (encoder_features=[]) {t_plain * 1e3:6.2f} ms: the default is "
              f"{t_s2s / t_plain:4.2f} x it")  # fmt: skip
    torch.set_num_threads(threads)

    # ---- (2) training throughput ----------------------------------------------------------------------
    print(f"\n== training throughput (50 episodes, batch {B}, CPU, torch threads {torch.get_num_threads()})")
    root_legacy = tmp / "door_like_legacy"  # the same frames with the legacy observation.context column
    write_dataset(root_legacy, make_episodes(50, seed=0, T=30, M=36), context_frames=schema.CONTEXT_FRAMES)
    rows = []
    size = {"device": "cpu", "max_exploration_steps": 30, "max_skill_steps": 40}
    for name, data_root in (
        ("seq2seq, episode table", root),
        ("seq2seq, legacy dataset (context)", root_legacy),
    ):
        pcfg = Seq2SeqConfig(**size)
        data_meta = LeRobotDatasetMetadata("local/synthetic", root=data_root)
        t0 = time.perf_counter()
        policy = make_policy(pcfg, ds_meta=data_meta)  # reads the episode table
        t_table = time.perf_counter() - t0
        pre, _ = make_pre_post_processors(pcfg, dataset_stats=data_meta.stats)
        keys = [k for k in data_meta.features if k.startswith("observation.")]
        ds = LeRobotDataset(
            "local/synthetic", root=data_root, delta_timestamps=delta(pcfg, data_meta.fps, keys)
        )
        dl = loader(ds, B)
        data_rate = loader_rate(dl, B, args.batches)
        batch = pre(next(iter(dl)))
        opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)

        def step(policy=policy, batch=batch, opt=opt) -> None:
            loss, _ = policy.forward(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()

        t_step = timeit(step, repeats=args.seq2seq_steps, warmup=2)
        rows.append((name, 1, data_rate, B / t_step))
        print(f"{name}: episode table of {len(policy._table)} episodes built in {1e3 * t_table:.0f} ms "
              "(policy creation)")  # fmt: skip

    act_train = act_policy()
    act_train.train()
    ds_act = LeRobotDataset(
        "local/synthetic", root=root, delta_timestamps=delta(act_train.config, meta.fps, [])
    )  # ACT reads one observation frame and a 50-step action chunk
    act_data = loader_rate(loader(ds_act, B), B, args.batches)
    x = torch.randn(B, 18)
    act_batch = {
        OBS_STATE: x,
        OBS_ENV_STATE: x,
        ACTION: torch.randn(B, 50, 6),
        "action_is_pad": torch.zeros(B, 50, dtype=torch.bool),
    }
    opt_act = torch.optim.AdamW(act_train.parameters(), lr=1e-5)

    def act_step() -> None:
        loss, _ = act_train.forward(act_batch)
        opt_act.zero_grad()
        loss.backward()
        opt_act.step()

    t_act_step = timeit(act_step, repeats=args.act_steps, warmup=1)
    rows.append(("ACT (default size)", 50, act_data, B / t_act_step))

    print(f"{'policy':34s} {'window':>6s} {'loader/s':>9s} {'model/s':>9s} {'both/s':>8s}")
    both = {}
    for name, window, data_rate, model_rate in rows:
        both[name] = 1 / (1 / data_rate + 1 / model_rate)
        print(f"{name:34s} {window:6d} {data_rate:9.1f} {model_rate:9.1f} {both[name]:8.1f}")
    ref = both["ACT (default size)"]
    for name in both:
        if name.startswith("seq2seq"):
            print(f"{name} / ACT samples/s (loader + model): {both[name] / ref:.1f} x")
    print(f"ACT model step at batch {B}: {t_act_step:.2f} s")


if __name__ == "__main__":
    main()

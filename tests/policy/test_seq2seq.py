"""Seq2Seq policy: the episode table, losses, shapes, the mixture, overfitting, execution, the bank,
save/load, validation."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.inference import ObservationSnapshot, PolicyRunner
from lerobot.policies.factory import make_policy

from dataset_tools import schema
from lerobot_seq2seq import Seq2SeqConfig
from lerobot_seq2seq.episodes import batch_fields
from lerobot_seq2seq.mdn import MixtureDensityHead, masked_nll, mixture, mode_of_most_likely
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from lerobot_seq2seq.serving import serving_contract
from tests.policy.conftest import M_MAX, T_MAX, batch_of, build, fit, small_config, training_dataset
from tests.policy.synthetic import make_episodes, write_dataset

EPISODE_LENGTH = 16  # synthetic episodes: 6 exploration + 10 skill frames


@pytest.mark.parametrize("backbone", ["transformer", "lstm"])
@pytest.mark.slow
def test_scalar_loss_and_backward(backbone, synthetic_root):
    cfg = small_config(backbone=backbone, oracle_weight=1.0)
    policy, pre, _ = build(cfg, synthetic_root)
    assert cfg.observation_delta_indices is None and cfg.action_delta_indices is None  # single frames
    batch = pre(batch_of(training_dataset(cfg, synthetic_root), [0, 5, 17, 40]))
    loss, info = policy.forward(batch)
    assert loss.dim() == 0 and torch.isfinite(loss)
    assert set(info) == {"nll", "length", "latent_mse"}
    loss.backward()
    grads = [p.grad for p in policy.parameters() if p.requires_grad]
    assert all(g is not None for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


@pytest.mark.slow
def test_oracle_all_steps_supervises_every_online_belief(synthetic_root):
    """oracle_all_steps: the oracle term is the mean of ||z_t - e||^2 over the valid exploration steps (not
    only z_T's), checked against that formula on the model's own online beliefs."""
    torch.manual_seed(0)
    cfg = small_config(oracle_weight=1.0, oracle_all_steps=True, dropout=0.0)
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    batch = pre(batch_of(training_dataset(cfg, synthetic_root), [0, 5, 17]))
    ep = policy._episodes(batch)
    hidden = batch[schema.HIDDEN_STATE].reshape(-1, 3)
    z_all = policy.model.encode(ep.explore_obs, ep.explore_act)  # (B, T, 3)
    n = ep.explore_lengths
    want = torch.stack([((z_all[b, : n[b]] - hidden[b]) ** 2).sum(-1).mean() for b in range(len(n))]).mean()
    got = policy.model.losses(ep, hidden)["latent_mse"]
    torch.testing.assert_close(got, want)
    z_T = policy.model.last(z_all, n)
    only_last = ((z_T - hidden) ** 2).sum(-1).mean()
    assert not torch.isclose(got, only_last)  # the option changes the term
    policy.config.oracle_all_steps = False
    torch.testing.assert_close(policy.model.losses(ep, hidden)["latent_mse"], only_last)


@pytest.mark.slow
def test_wide_oracle_supervises_a_3d_head_of_the_belief(synthetic_root, tmp_path):
    """oracle_weight > 0 with latent_dim > 3: Eq. 7 on a linear 3-D head of z_T (Seq2Seq.estimate), trained
    with the rest, saved and loaded; latent_dim == 3 keeps z_T as the estimate and has no head."""
    torch.manual_seed(0)
    assert build(small_config(oracle_weight=1.0), synthetic_root)[0].model.oracle_head is None
    assert build(small_config(latent_dim=8), synthetic_root)[0].model.oracle_head is None  # no oracle term
    cfg = small_config(oracle_weight=1.0, latent_dim=8)
    policy, pre, _ = build(cfg, synthetic_root)
    batch = pre(batch_of(training_dataset(cfg, synthetic_root), [0, 5, 17]))
    ep = policy._episodes(batch)
    hidden = batch[schema.HIDDEN_STATE].reshape(-1, 3)
    policy.eval()
    z_T = policy.model.last(policy.model.encode(ep.explore_obs, ep.explore_act), ep.explore_lengths)  # (B, 8)
    head = policy.model.oracle_head
    want = ((head(z_T) - hidden) ** 2).sum(-1).mean()
    torch.testing.assert_close(policy.model.losses(ep, hidden)["latent_mse"], want)
    policy.train()
    _, info = policy.forward(batch)
    assert "latent_mse" in info
    loss = policy.model.losses(ep, hidden)["latent_mse"]
    loss.backward()
    assert head.weight.grad is not None and float(head.weight.grad.abs().sum()) > 0
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = Seq2SeqPolicy.from_pretrained(tmp_path / "ckpt")
    torch.testing.assert_close(loaded.model.oracle_head.weight, head.weight)


@pytest.mark.slow
def test_wrench_reference_start_cancels_a_constant_sensor_bias(synthetic_root):
    """wrench_reference="start": the encoder sees the wrench relative to the exploration's first reading, so
    a constant offset of the sensor's zero changes no belief; the absolute reading does change them."""
    torch.manual_seed(0)
    batch_idx = [0, 5, 17]
    beliefs = {}
    for ref, k in (("start", 1), ("start", 5), ("absolute", 1)):
        cfg = small_config(wrench_reference=ref, wrench_reference_frames=k)
        policy, pre, _ = build(cfg, synthetic_root)
        policy.eval()
        ep = policy._episodes(pre(batch_of(training_dataset(cfg, synthetic_root), batch_idx)))
        offset = torch.zeros(18)
        offset[:6] = torch.tensor([2.0, -1.0, 0.5, 0.3, 0.0, -0.2])  # standardised units
        z = policy.model.encode(ep.explore_obs, ep.explore_act)
        z_biased = policy.model.encode(ep.explore_obs + offset, ep.explore_act)
        beliefs[ref, k] = (z, z_biased)
    torch.testing.assert_close(*beliefs["start", 1], atol=1e-5, rtol=0)
    torch.testing.assert_close(*beliefs["start", 5], atol=1e-5, rtol=0)
    assert (beliefs["absolute", 1][0] - beliefs["absolute", 1][1]).abs().max() > 1e-3
    assert (beliefs["start", 1][0] - beliefs["start", 5][0]).abs().max() > 1e-3  # k is used


@pytest.mark.slow
def test_wrench_scale_augmentation_scales_the_wrench_about_its_start_per_sample(synthetic_root):
    """One scale per sample, log-std sigma, about the mean r of the first k readings (the free-space
    offset is kept: r + s * (w - r)), for either reference; pose, velocity and evaluation untouched."""
    for ref, k in (("start", 1), ("start", 5), ("absolute", 5)):
        cfg = small_config(
            augment_wrench_scale=0.2, augment_wrench_noise=[0.0, 0.0], wrench_reference=ref,
            wrench_reference_frames=k,
        )  # fmt: skip
        policy, _, _ = build(cfg, synthetic_root)
        torch.manual_seed(0)
        obs = torch.randn(4000, 7, 18) + 3.0  # an offset: scaling about zero would move it
        policy.train()
        out = policy.model.augment(obs)
        policy.eval()
        assert torch.equal(out[..., 6:], obs[..., 6:])  # pose and velocity untouched
        r = obs[:, :k, :6].mean(dim=1, keepdim=True)  # (N, 1, 6) the start reading
        rel, rel0 = out[..., :6] - r, obs[..., :6] - r
        s = (rel * rel0).sum((1, 2)) / (rel0 * rel0).sum((1, 2))  # (N,) least-squares scale of each sample
        torch.testing.assert_close(rel, s.view(-1, 1, 1) * rel0, rtol=1e-5, atol=1e-4)  # one per sample
        assert float(s.log().std()) == pytest.approx(0.2, rel=0.08) and abs(float(s.log().mean())) < 0.02
        assert torch.equal(policy.model.augment(obs), obs)  # eval: no augmentation
        if ref == "start":  # what the encoder sees: the referenced wrench, scaled
            ref_out = out[..., :6] - policy.model.start_reference(out[..., :6], k)
            ref_in = obs[..., :6] - policy.model.start_reference(obs[..., :6], k)
            torch.testing.assert_close(ref_out, s.view(-1, 1, 1) * ref_in, rtol=1e-5, atol=1e-4)


def test_the_start_reference_is_a_causal_running_mean_of_the_first_k_readings():
    from lerobot_seq2seq.modeling_seq2seq import Seq2Seq

    torch.manual_seed(0)
    w = torch.randn(3, 12, 6)  # (B, T, 6)
    ref = Seq2Seq.start_reference(w, 4)
    assert ref.shape == w.shape
    for t in range(12):
        want = w[:, : min(t, 3) + 1].mean(dim=1)  # readings 0..min(t, k-1)
        torch.testing.assert_close(ref[:, t], want)
    torch.testing.assert_close(Seq2Seq.start_reference(w, 1), w[:, :1].expand(-1, 12, -1))
    torch.testing.assert_close(Seq2Seq.start_reference(w[:, :2], 4), Seq2Seq.start_reference(w, 4)[:, :2])
    # causal: a change after step t moves no reference at or before t
    w2 = w.clone()
    w2[:, 2:] += 5.0
    torch.testing.assert_close(Seq2Seq.start_reference(w2, 4)[:, :2], ref[:, :2])
    # white noise: the offset the reference leaves has variance sigma^2 / k
    noise = torch.randn(20000, 8, 6)
    for k in (1, 5):
        left = Seq2Seq.start_reference(noise, k)[:, -1]  # (N, 6)
        assert float(left.std()) == pytest.approx(k**-0.5, rel=0.05)


def test_wrench_augmentation_is_a_per_sample_bias_plus_noise_in_physical_units(synthetic_root):
    cfg = small_config(augment_wrench_bias=[1.5, 0.03], augment_wrench_noise=[0.0, 0.0])
    policy, _, _ = build(cfg, synthetic_root)
    scale = policy.model.wrench_scale
    assert torch.all(scale > 0) and not torch.all(scale == 1)  # the normaliser's std, fixed at creation
    obs = torch.zeros(4000, 7, 18)
    policy.train()
    torch.manual_seed(0)
    d = policy.model.augment(obs) - obs  # (N, T, 18)
    torch.testing.assert_close(d[:, 1:, :6], d[:, :1, :6].expand(-1, 6, -1))  # one constant per sample
    assert d[..., 6:].abs().max() == 0  # pose and velocity untouched
    physical = d[:, 0, :6] * scale  # back to N, N m
    np.testing.assert_allclose(physical.std(0).numpy(), [1.5] * 3 + [0.03] * 3, rtol=0.08)
    policy.model.config.augment_wrench_noise = [0.3, 0.0]
    noisy = policy.model.augment(obs)[:, :, :3] * scale[:3]
    assert float((noisy[:, 1:] - noisy[:, :1]).std()) == pytest.approx(0.3 * 2**0.5, rel=0.08)
    policy.eval()
    assert torch.equal(policy.model.augment(obs), obs)  # training only


def test_exploration_bank_and_statistics_come_from_the_dataset(synthetic_root, synthetic_episodes):
    policy, _, _ = build(small_config(), synthetic_root)
    assert policy.config.exploration_bank_size == len(synthetic_episodes)
    assert policy.config.input_features.keys() == {schema.OBS_STATE}  # labels are no inputs
    T = int((synthetic_episodes[3]["phases"] == 0).sum())
    assert int(policy.bank_lengths[3]) == T
    np.testing.assert_allclose(policy.bank_actions[3, :T].numpy(), synthetic_episodes[3]["actions"][:T])
    assert float(policy.bank_actions[3, T:].abs().sum()) == 0.0
    assert torch.all(policy.model.viapoint_scale > 0)


def test_the_table_holds_each_episode_as_the_preprocessor_sees_it(synthetic_root, synthetic_episodes):
    """Every pair is its episode, exploration observations standardised by the preprocessor itself: the
    same numbers select_action is fed at run time (raw states through `pre`)."""
    policy, pre, _ = build(small_config(), synthetic_root)
    for i in (0, 7, 23):
        e = synthetic_episodes[i]
        n_e = int((e["phases"] == 0).sum())
        ep = policy._episodes({"episode_index": torch.tensor([i])})
        seen = pre({schema.OBS_STATE: torch.from_numpy(e["states"][:n_e])})[schema.OBS_STATE]  # (n_e, 18)
        assert torch.equal(ep.explore_obs[0, :n_e], seen)  # bit for bit
        assert float(ep.explore_obs[0, n_e:].abs().sum()) == 0.0
        assert torch.equal(ep.explore_act[0, :n_e], torch.from_numpy(e["actions"][:n_e]))
        target = np.cumsum(e["actions"].astype(np.float64), axis=0)  # (16, 6) p = cumsum(a)
        np.testing.assert_allclose(ep.skill_target[0, :10].numpy(), target[n_e:], atol=1e-6)
        np.testing.assert_allclose(ep.skill_prev[0, :10].numpy(), target[n_e - 1 : -1], atol=1e-6)
        assert ep.explore_mask[0].tolist() == [t < n_e for t in range(T_MAX)]
        assert ep.skill_mask[0].tolist() == [m < 10 for m in range(M_MAX)]


def test_select_action_records_the_numbers_training_reads(synthetic_root, synthetic_episodes):
    """Replaying episode 5's observations through pre + select_action fills the exploration buffer with
    exactly the table's standardised exploration of episode 5."""
    policy, pre, _ = build(small_config(), synthetic_root)
    policy.eval()
    e = synthetic_episodes[5]
    for t in range(6):  # the exploration of every bank entry has 6 steps
        policy.select_action(pre({schema.OBS_STATE: torch.from_numpy(e["states"][t])}))
    table = policy._episodes({"episode_index": torch.tensor([5])})
    assert torch.equal(policy._state["obs"][0, :6], table.explore_obs[0, :6])


def test_every_frame_of_an_episode_gives_its_pair(synthetic_root):
    """Whichever frame LeRobot draws, the model sees the same whole pair: frames 0 and 15 of episode 0."""
    cfg = small_config()
    policy, pre, _ = build(cfg, synthetic_root)
    ds = training_dataset(cfg, synthetic_root)
    first = policy._episodes(pre(batch_of(ds, [0])))
    last = policy._episodes(pre(batch_of(ds, [EPISODE_LENGTH - 1])))
    other = policy._episodes(pre(batch_of(ds, [EPISODE_LENGTH])))
    for name in batch_fields():
        assert torch.equal(getattr(first, name), getattr(last, name)), name
    assert not torch.equal(first.explore_obs, other.explore_obs)
    assert int(first.explore_mask.sum()) == 6 and int(first.skill_mask.sum()) == 10


@pytest.mark.slow
def test_a_dataset_with_the_legacy_context_trains_the_same(tmp_path, synthetic_root, synthetic_episodes):
    """An old dataset carrying observation.context is read the new way: its column is ignored, and pairs
    and loss equal those of the same frames without it."""
    old = tmp_path / "old"
    write_dataset(old, synthetic_episodes, context_frames=schema.CONTEXT_FRAMES)
    cfg_a, cfg_b = small_config(oracle_weight=1.0), small_config(oracle_weight=1.0)
    new_policy, new_pre, _ = build(cfg_a, synthetic_root)
    old_policy, old_pre, _ = build(cfg_b, old)
    assert schema.CONTEXT not in cfg_b.input_features
    old_policy.load_state_dict(new_policy.state_dict())
    frames = [0, 5, 17, 40, 100]
    new_batch = new_pre(batch_of(training_dataset(cfg_a, synthetic_root), frames))
    old_batch = old_pre(batch_of(training_dataset(cfg_b, old), frames))
    assert old_batch[schema.CONTEXT].shape == (5, schema.CONTEXT_FRAMES * schema.CONTEXT_CHANNELS)
    a, b = new_policy._episodes(new_batch), old_policy._episodes(old_batch)
    for name in batch_fields():
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    new_policy.eval(), old_policy.eval()
    assert torch.equal(new_policy.forward(new_batch)[0], old_policy.forward(old_batch)[0])


@pytest.mark.slow
def test_the_bank_keeps_the_episodes_that_reached_forward(tmp_path, distinct_root):
    """lerobot-train hands the policy the whole dataset's metadata, with --dataset.episodes too: the saved
    bank (and select_action's) is the episodes the training batches came from; eval batches add nothing."""
    cfg = small_config()
    policy, pre, _ = build(cfg, distinct_root)
    full_bank = policy.bank_actions.clone()
    assert len(torch.unique(full_bank, dim=0)) == 24  # every exploration its own
    chosen = [2, 5, 11]
    ds = training_dataset(cfg, distinct_root, episodes=chosen)  # what --dataset.episodes=[2,5,11] reads
    assert len(ds) == 3 * EPISODE_LENGTH
    policy.train()
    policy.forward(pre(batch_of(ds, list(range(0, len(ds), 5)))))
    policy.eval()
    policy.forward(pre(batch_of(training_dataset(cfg, distinct_root), [16 * 20])))  # an eval episode
    actions, lengths, _ = policy.exploration_bank()
    assert torch.equal(actions, full_bank[chosen]) and lengths.tolist() == [6, 6, 6]
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = Seq2SeqPolicy.from_pretrained(tmp_path / "ckpt")
    assert loaded.config.exploration_bank_size == 3 and policy.config.exploration_bank_size == 24
    assert torch.equal(loaded.bank_actions, full_bank[chosen])
    loaded.reset()
    loaded.select_action({schema.OBS_STATE: torch.zeros(4, schema.STATE_DIM)})
    assert loaded._state["choice"].max() < 3
    untrained, _, _ = build(small_config(), distinct_root)  # no training step yet: every episode
    untrained.save_pretrained(tmp_path / "untrained")
    assert Seq2SeqPolicy.from_pretrained(tmp_path / "untrained").config.exploration_bank_size == 24


def test_unknown_episodes_and_missing_table_are_explained(tmp_path, synthetic_root):
    policy, _, _ = build(small_config(), synthetic_root)
    with pytest.raises(
        KeyError, match=re.escape("episode_index [24, 99] of this batch is not in the policy's")
    ):
        policy.forward({"episode_index": torch.tensor([3, 24, 99])})
    with pytest.raises(KeyError, match=re.escape("needs 'episode_index' in the batch")):
        policy.forward({schema.OBS_STATE: torch.zeros(2, schema.STATE_DIM)})
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = Seq2SeqPolicy.from_pretrained(tmp_path / "ckpt")
    with pytest.raises(RuntimeError, match=re.escape("has no episode table: it trains only when created")):
        loaded.forward({"episode_index": torch.tensor([0])})


def test_episodes_the_policy_cannot_take_are_all_listed(tmp_path):
    episodes = make_episodes(4, seed=3)
    episodes[1]["phases"][:] = 0.0  # no skill
    episodes[3]["phases"] = np.concatenate([np.ones(3), np.zeros(13)]).astype(np.float32)  # skill first
    root = tmp_path / "bad"
    write_dataset(root, episodes)
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    with pytest.raises(ValueError) as ei:
        make_policy(small_config(), ds_meta=meta)
    msg = str(ei.value)
    assert msg.startswith(f"The policy cannot train on 2 episode(s) of {root}: episode 1: not exploration")
    assert "episode 3: not exploration then skill (exploration frames 13, skill frames 3)" in msg
    with pytest.raises(
        ValueError, match=re.escape("episode 0: 6 exploration and 10 skill frames, more than")
    ):
        make_policy(small_config(max_exploration_steps=4), ds_meta=LeRobotDatasetMetadata("l/x", root=root))


@pytest.mark.slow
def test_forward_does_not_mutate_the_batch(synthetic_root):
    cfg = small_config(oracle_weight=1.0)
    policy, pre, _ = build(cfg, synthetic_root)
    batch = pre(batch_of(training_dataset(cfg, synthetic_root), [1, 2]))
    before = {k: v.clone() for k, v in batch.items() if isinstance(v, torch.Tensor)}
    keys = set(batch)
    policy.forward(batch)
    policy.plan_episodes(batch)
    assert set(batch) == keys
    for k, v in before.items():
        assert torch.equal(batch[k], v), k


def test_mixture_log_prob_matches_a_direct_computation():
    torch.manual_seed(0)
    B, K, D = 2, 3, 2
    mean, scale, logits = torch.randn(B, K, D), torch.rand(B, K, D) + 0.1, torch.randn(B, K)
    x = torch.randn(B, D)
    dist = mixture(mean, scale, logits)
    w = torch.softmax(logits, dim=-1)
    direct = torch.zeros(B)
    for b in range(B):
        total = 0.0
        for k in range(K):
            density = 1.0
            for d in range(D):
                s, m = float(scale[b, k, d]), float(mean[b, k, d])
                density *= math.exp(-0.5 * ((float(x[b, d]) - m) / s) ** 2) / (s * math.sqrt(2 * math.pi))
            total += float(w[b, k]) * density
        direct[b] = math.log(total)
    assert torch.allclose(dist.log_prob(x), direct, atol=1e-5)
    best = logits.argmax(-1)
    assert torch.equal(mode_of_most_likely(mean, logits), mean[torch.arange(B), best])


def test_mixture_head_shapes_and_masked_nll_ignores_padding():
    head = MixtureDensityHead(dim_in=8, dim_out=6, n_components=4, min_std=1e-3)
    h = torch.randn(3, 5, 8)
    dist = head(h)
    assert dist.batch_shape == (3, 5) and dist.event_shape == (6,)
    assert float(dist.component_distribution.stddev.min().detach()) >= 1e-3
    target, mask = torch.randn(3, 5, 6), torch.tensor([[1, 1, 1, 0, 0]] * 3, dtype=torch.bool)
    poisoned = target.clone()
    poisoned[~mask] = float("nan")
    assert torch.allclose(masked_nll(dist, target, mask), masked_nll(dist, poisoned, mask))


@pytest.mark.parametrize(("backbone", "steps"), [("transformer", 600), ("lstm", 2000)])
@pytest.mark.slow
def test_overfits_a_hidden_offset_task(backbone, steps, synthetic_root, synthetic_episodes):
    """The planned via-points must reproduce the skill that depends on the hidden offset. The synthetic
    wrench carries the offset from the first reading on (a real exploration starts in free space), so the
    start reference would remove part of it: this capacity check reads the absolute wrench, unaugmented."""
    torch.manual_seed(0)
    cfg = small_config(
        backbone=backbone, n_components=2, wrench_reference="absolute", augment_wrench_noise=[0.0, 0.0]
    )
    policy, pre, _ = build(cfg, synthetic_root)
    ds = training_dataset(cfg, synthetic_root)
    starts = np.cumsum([0] + [len(ep["actions"]) for ep in synthetic_episodes])[:-1]
    batch = pre(batch_of(ds, [int(s) for s in starts]))  # one frame per episode
    fit(policy, batch, steps)
    chunk = policy.plan_episodes(batch)  # (B, M, 6)
    assert chunk.shape == (len(synthetic_episodes), M_MAX, 6)
    ep = policy._episodes(batch)
    viapoints, lengths = policy.plan_from_exploration(ep.explore_obs, ep.explore_act, ep.explore_lengths)
    planned, truth = viapoints[:, :10].numpy(), ep.skill_target[:, :10].numpy()  # (B, 10, 6)
    err = np.abs(planned - truth)[..., [0, 1, 5]].mean((0, 1))
    blind = np.abs(truth - truth.mean(0))[..., [0, 1, 5]].mean((0, 1))  # the best plan that ignores T_e
    assert np.all(err < 0.5 * blind), (err, blind)
    assert float((lengths == 10).float().mean()) >= 0.8, lengths  # the length head plans M = 10 steps
    executed = (chunk.abs().sum(-1) > 0).sum(1)
    assert torch.equal(executed, lengths)  # the chunk stops where the plan does


def _rollout(policy, pre, episodes, n_steps, drop_queued: bool = False):
    """Feed the recorded observations of `episodes` step by step (an env stand-in); `drop_queued`: call
    LeRobot's drop_queued_actions() before every step, as its inference engines do on a new instruction."""
    policy.reset()
    actions = []
    for t in range(n_steps):
        obs = torch.stack([torch.from_numpy(ep["states"][min(t, len(ep["states"]) - 1)]) for ep in episodes])
        batch = pre({schema.OBS_STATE: obs})
        if drop_queued:
            policy.drop_queued_actions()
        actions.append(policy.select_action(batch))
    return torch.stack(actions, dim=1)  # (B, n_steps, 6)


@pytest.mark.slow
def test_drop_queued_actions_keeps_the_exploration_and_the_plan(synthetic_root, synthetic_episodes):
    """The plan is made once from the episode's exploration and then executed (no language to re-condition
    on): the policy declares no action queue, so LeRobot's drop_queued_actions() leaves the episode alone."""
    policy, pre, _ = build(small_config(bank_seed=3), synthetic_root)
    policy.eval()
    assert type(policy)._action_queue_attrs == ()
    plain = _rollout(policy, pre, synthetic_episodes[:2], T_MAX + M_MAX)
    assert policy.planned_viapoints is not None and policy.count_queued_actions() == 0
    dropped = _rollout(policy, pre, synthetic_episodes[:2], T_MAX + M_MAX, drop_queued=True)
    assert torch.equal(plain, dropped)


def test_lerobot_chunk_runner_runs_the_episode_as_select_action(distinct_root, synthetic_episodes):
    """LeRobot's chunk runner (what lerobot-policy-server runs) takes the policy by its own contract
    (`chunk_inference_spec`: chunks of one action) and gives, observation by observation, the actions of
    select_action in-process: the exploration, then the plan made once. reset(full=True), the server's
    `reset` control, starts a new episode; reset(full=False), its `invalidate`, keeps the plan."""
    cfg = small_config(bank_seed=3)
    policy, pre, post = build(cfg, distinct_root)
    policy.eval()
    contract = serving_contract("door_open")
    runner = PolicyRunner(
        policy, pre, post, action_interval=0.1, features=contract.features, action_feature=contract.action
    )
    assert (runner.capabilities.prediction_steps, runner.capabilities.execution_steps) == (1, 1)
    episode, n = synthetic_episodes[0], T_MAX + M_MAX

    def served(steps: int = n, invalidate_at: int | None = None) -> torch.Tensor:
        runner.reset(full=True)
        actions = []
        for t in range(steps):
            if t == invalidate_at:
                runner.reset(full=False)
            state = np.asarray(episode["states"][min(t, len(episode["states"]) - 1)], dtype=np.float32)
            chunk = runner.predict(ObservationSnapshot({schema.OBS_STATE: state}, 0.0, ""))
            actions.append(chunk.canonical_actions[0])  # (6,)
        return torch.stack(actions)  # (steps, 6)

    def reseed() -> None:  # the same bank draws
        policy._generator = torch.Generator().manual_seed(cfg.bank_seed)

    reseed()
    local = _rollout(policy, pre, [episode], n)[0]  # (n, 6)
    reseed()
    served(steps=T_MAX // 2)  # an episode cut short: reset() forgets it
    reseed()
    assert torch.allclose(served(), local, atol=1e-6)
    assert policy.planned_lengths is not None and int(policy.planned_lengths[0]) > 0
    reseed()
    assert torch.allclose(served(invalidate_at=T_MAX + 2), local, atol=1e-6)
    other = served()  # the next draw: another exploration of this bank
    assert not torch.allclose(other, local, atol=1e-6)


def test_select_action_explores_then_executes_a_plan_per_env(synthetic_root, synthetic_episodes):
    cfg = small_config(bank_seed=3)
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    B = 4
    actions = _rollout(policy, pre, synthetic_episodes[:B], T_MAX + M_MAX + 2)
    assert actions.shape == (B, T_MAX + M_MAX + 2, 6)
    choice = policy._state["choice"]
    for b in range(B):
        T = int(policy.bank_lengths[choice[b]])
        torch.testing.assert_close(
            actions[b, :T], policy.bank_actions[choice[b], :T]
        )  # the expert's exploration
    assert len(policy.online_latents) == int(policy.bank_lengths[choice].max())
    assert policy.online_latents[0].shape == (B, cfg.latent_dim)
    assert policy.planned_viapoints is not None and policy.planned_viapoints.shape == (B, M_MAX, 6)
    bound = torch.tensor(cfg.max_action_step)
    assert torch.all(actions.abs() <= bound + 1e-7)
    # The hidden state is never needed at inference: the batch above only had observation.state.


def test_save_load_round_trip_gives_identical_actions(tmp_path, synthetic_root, synthetic_episodes):
    cfg = small_config()
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    before = _rollout(policy, pre, synthetic_episodes[:3], T_MAX + M_MAX)
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = Seq2SeqPolicy.from_pretrained(tmp_path / "ckpt")
    assert loaded.config.exploration_bank_size == len(synthetic_episodes)
    assert torch.equal(loaded.bank_actions, policy.bank_actions)
    after = _rollout(loaded, pre, synthetic_episodes[:3], T_MAX + M_MAX)
    assert torch.equal(before, after)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"backbone": "gru"},
            "Seq2SeqConfig.backbone='gru' is invalid: expected one of ('transformer', 'lstm')",
        ),
        ({"plan_sampling": "beam"}, "Seq2SeqConfig.plan_sampling='beam' is invalid: expected one of"),
        ({"n_components": 0}, "Seq2SeqConfig.n_components=0 is invalid: expected an integer >= 1"),
        (
            {"dim_model": 30, "n_heads": 4},
            "Seq2SeqConfig.dim_model=30 is invalid: expected a multiple of n_heads=4",
        ),
        ({"min_std": 0.0}, "Seq2SeqConfig.min_std=0.0 is invalid: expected a float > 0"),
        ({"oracle_weight": 1.0, "latent_dim": 2}, "Seq2SeqConfig.latent_dim=2 is invalid: expected >= 3"),
        ({"oracle_all_steps": True}, "Seq2SeqConfig.oracle_all_steps=True is invalid: expected false unless"),
        ({"wrench_reference": "mean"}, "Seq2SeqConfig.wrench_reference='mean' is invalid: expected one of"),
        (
            {"wrench_reference_frames": 0},
            "Seq2SeqConfig.wrench_reference_frames=0 is invalid: expected an integer >= 1",
        ),
        ({"augment_wrench_bias": [1.0]}, "Seq2SeqConfig.augment_wrench_bias=[1.0] is invalid: expected two"),
        ({"max_action_step": [0.1]}, "Seq2SeqConfig.max_action_step=[0.1] is invalid: expected 6 positive"),
        ({"anchor_frames": 4}, "Seq2SeqConfig.anchor_frames=4 is invalid: expected 0 (the window data path"),
        (
            {"episode_context": False},
            "Seq2SeqConfig.episode_context=False is invalid: expected true (the window data path was removed",
        ),
    ],
)
def test_config_validation_names_field_value_and_allowed(overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Seq2SeqConfig(device="cpu", **overrides)


def test_dataset_missing_features_names_the_missing_keys(tmp_path):
    episodes = make_episodes(2, seed=1)
    root = tmp_path / "bad"
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    feats = schema.features(with_hidden_state=False)
    del feats[schema.PHASE]
    ds = LeRobotDataset.create(repo_id="local/bad", fps=10, features=feats, root=root, use_videos=False)
    for ep in episodes:
        for t in range(len(ep["actions"])):
            ds.add_frame({schema.OBS_STATE: ep["states"][t], schema.ACTION: ep["actions"][t], "task": "x"})
        ds.save_episode()
    ds.finalize()
    meta = LeRobotDatasetMetadata("local/bad", root=root)
    with pytest.raises(ValueError, match=re.escape("The dataset lacks the feature(s) ['observation.phase']")):
        make_policy(small_config(), ds_meta=meta)


def test_oracle_without_labels_is_refused(tmp_path):
    root = tmp_path / "nolabels"
    write_dataset(root, make_episodes(2, seed=2, hidden=False))
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    with pytest.raises(ValueError, match=re.escape("needs the label 'observation.hidden_state'")):
        make_policy(small_config(oracle_weight=1.0), ds_meta=meta)


def test_policy_without_bank_explains_itself():
    cfg = small_config()
    cfg.input_features = copy.deepcopy({schema.OBS_STATE: _feature((schema.STATE_DIM,))})
    cfg.output_features = {schema.ACTION: _feature((schema.ACTION_DIM,), action=True)}
    policy = Seq2SeqPolicy(cfg)
    with pytest.raises(RuntimeError, match="empty exploration bank"):
        policy.select_action({schema.OBS_STATE: torch.zeros(1, schema.STATE_DIM)})


def test_wrong_state_shape_is_reported():
    cfg = small_config()
    cfg.input_features = {schema.OBS_STATE: _feature((12,))}
    cfg.output_features = {schema.ACTION: _feature((schema.ACTION_DIM,), action=True)}
    with pytest.raises(
        ValueError, match=re.escape("Feature 'observation.state' has shape (12,), expected (18,)")
    ):
        Seq2SeqPolicy(cfg)


def _feature(shape, action=False):
    from lerobot.configs.types import FeatureType, PolicyFeature

    return PolicyFeature(type=FeatureType.ACTION if action else FeatureType.STATE, shape=shape)


@pytest.mark.parametrize("lag", [1, 2])
@pytest.mark.slow
def test_known_latency_gives_the_encoder_the_sequence_it_saw_without_latency(
    synthetic_root, synthetic_episodes, lag
):
    """observation_latency_steps L, fed the observations L steps late (the env's latency): the same
    exploration, then L steps holding still, then the plan of the latency-free run, shifted by L."""
    cfg = small_config(bank_seed=3)
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    episodes, n = synthetic_episodes[:3], T_MAX + M_MAX
    clean = _rollout(policy, pre, episodes, n)
    clean_obs, clean_plan = policy._state["obs"].clone(), policy.planned_viapoints.clone()
    choice = policy._state["choice"]

    policy.config.observation_latency_steps = lag
    policy._generator = torch.Generator().manual_seed(cfg.bank_seed)  # the same explorations
    late = [
        {"states": np.concatenate([np.repeat(e["states"][:1], lag, axis=0), e["states"]])} for e in episodes
    ]
    delayed = _rollout(policy, pre, late, n + lag)
    assert torch.equal(policy._state["choice"], choice)
    assert torch.equal(policy._state["obs"], clean_obs)  # the encoder's input: as without latency
    assert torch.equal(policy.planned_viapoints, clean_plan)
    for b in range(len(episodes)):
        T = int(policy.bank_lengths[choice[b]])
        assert torch.equal(delayed[b, :T], clean[b, :T])  # the exploration
        assert torch.equal(delayed[b, T : T + lag], torch.zeros(lag, 6))  # holding still
        assert torch.equal(delayed[b, T + lag :], clean[b, T:])  # the same skill, L steps later

    policy.config.observation_latency_steps = 0
    policy._generator = torch.Generator().manual_seed(cfg.bank_seed)
    unaware = _rollout(policy, pre, late, n + lag)  # latency the policy is not told of: another plan
    assert not torch.equal(policy.planned_viapoints, clean_plan)
    assert unaware.shape == delayed.shape


def test_observation_latency_steps_is_validated():
    with pytest.raises(ValueError, match="observation_latency_steps=-1 is invalid: expected an integer in"):
        small_config(observation_latency_steps=-1)


# ── the sensor-zero defaults (0.2.0) and what older checkpoints meant ──────────────────────────────────────


def test_the_defaults_reference_the_wrench_to_its_start_and_augment_noise():
    cfg = Seq2SeqConfig(device="cpu")
    assert (cfg.wrench_reference, cfg.wrench_reference_frames) == ("start", 5)
    assert cfg.augment_wrench_noise == [0.3, 0.01] and cfg.augment_wrench_bias == [0.0, 0.0]
    assert cfg.augment_wrench_scale == 0.15  # 0.3.0


def test_a_checkpoint_saved_without_the_sensor_zero_fields_is_read_as_it_was_saved(tmp_path, synthetic_root):
    """A config.json from before the fields existed (the absolute-wrench era) keeps its meaning; one that
    has them keeps its values; a value set on purpose (not today's default) is not overwritten."""
    import json

    from lerobot_seq2seq.configuration_seq2seq import (
        LEGACY_DEFAULTS,
        RELEASE_DEFAULTS,
        restore_legacy_defaults,
    )
    from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy

    policy, _, _ = build(small_config(), synthetic_root)
    ckpt = tmp_path / "ckpt"
    policy.save_pretrained(ckpt)
    saved = json.loads((ckpt / "config.json").read_text())
    assert {k: saved[k] for k in LEGACY_DEFAULTS} == {
        "wrench_reference": "start", "wrench_reference_frames": 5, "augment_wrench_noise": [0.3, 0.01],
        "augment_wrench_scale": 0.15, "encoder_features": ["pose_increment", "pose_from_start"],
        "encoder_feature_floor": [5e-4, 3e-3],
    }  # fmt: skip
    assert {k: saved[k] for k in LEGACY_DEFAULTS} == RELEASE_DEFAULTS["0.4.0"]
    now = Seq2SeqPolicy.from_pretrained(ckpt)
    assert (now.config.wrench_reference, now.config.wrench_reference_frames) == ("start", 5)
    assert now.config.encoder_features == ["pose_increment", "pose_from_start"]
    # a checkpoint of the paper's tokens (no geometry features: every release before 0.4.0)
    paper_tokens = small_config(encoder_features=[], encoder_feature_floor=[1e-4, 1e-3])
    legacy, _, _ = build(paper_tokens, synthetic_root)
    ckpt = tmp_path / "legacy"
    legacy.save_pretrained(ckpt)
    saved = json.loads((ckpt / "config.json").read_text())
    # saved by 0.3.0, before the features existed: read without them, its weights load as they are
    v030 = {k: v for k, v in saved.items() if not k.startswith("encoder_feature")}
    (ckpt / "config.json").write_text(json.dumps(v030))
    loaded030 = Seq2SeqPolicy.from_pretrained(ckpt)
    assert loaded030.config.encoder_features == [] and loaded030.config.encoder_feature_floor == [1e-4, 1e-3]
    assert not any("feature_" in k for k in loaded030.state_dict())
    obs, act = torch.randn(2, 6, 18), torch.zeros(2, 6, 6)
    torch.testing.assert_close(loaded030.model.encode(obs, act), legacy.model.encode(obs, act))
    # saved by 0.2.0 before the scale option existed (an "(absolute wrench)" run: the reference saved)
    v020 = {k: v for k, v in v030.items() if k != "augment_wrench_scale"} | {"wrench_reference": "absolute"}
    (ckpt / "config.json").write_text(json.dumps(v020))
    cfg020 = Seq2SeqPolicy.from_pretrained(ckpt).config
    assert cfg020.augment_wrench_scale == 0.0 and cfg020.wrench_reference == "absolute"
    assert cfg020.augment_wrench_noise == [0.3, 0.01] and cfg020.encoder_features == []
    for k in LEGACY_DEFAULTS:
        del saved[k]
    (ckpt / "config.json").write_text(json.dumps(saved))
    old = Seq2SeqPolicy.from_pretrained(ckpt)
    assert old.config.wrench_reference == "absolute" and old.config.wrench_reference_frames == 1
    assert old.config.augment_wrench_noise == [0.0, 0.0] and old.config.augment_wrench_scale == 0.0
    # read the old way: the beliefs change under a bias, the new default's do not
    offset = torch.zeros(18)
    offset[:6] = 1.0
    assert not torch.allclose(old.model.encode(obs, act), old.model.encode(obs + offset, act), atol=1e-4)
    torch.testing.assert_close(now.model.encode(obs, act), now.model.encode(obs + offset, act))
    # set on purpose (e.g. --policy.wrench_reference_frames=3 when fine-tuning): kept
    cfg = Seq2SeqConfig(device="cpu", wrench_reference_frames=3)
    assert restore_legacy_defaults(cfg, set()) == [
        "wrench_reference", "augment_wrench_noise", "augment_wrench_scale", "encoder_features",
        "encoder_feature_floor",
    ]  # fmt: skip
    assert cfg.wrench_reference_frames == 3 and cfg.wrench_reference == "absolute"

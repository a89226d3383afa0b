"""Seq2Seq policy: losses, shapes, masks, the mixture, overfitting, execution, save/load, validation."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy

from dataset_tools import schema
from lerobot_seq2seq import Seq2SeqConfig
from lerobot_seq2seq.mdn import MixtureDensityHead, masked_nll, mixture, mode_of_most_likely
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from tests.policy.conftest import M_MAX, T_MAX, batch_of, build, small_config, windowed_dataset
from tests.policy.synthetic import make_episodes, write_dataset


@pytest.mark.parametrize("backbone", ["transformer", "lstm"])
def test_scalar_loss_and_backward(backbone, synthetic_root):
    cfg = small_config(backbone=backbone, oracle_weight=1.0)
    policy, pre, _ = build(cfg, synthetic_root)
    batch = pre(batch_of(windowed_dataset(cfg, synthetic_root), [0, 5, 17, 40]))
    loss, info = policy.forward(batch)
    assert loss.dim() == 0 and torch.isfinite(loss)
    assert set(info) == {"nll", "length", "latent_mse"}
    loss.backward()
    grads = [p.grad for p in policy.parameters() if p.requires_grad]
    assert all(g is not None for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_exploration_bank_and_statistics_come_from_the_dataset(synthetic_root, synthetic_episodes):
    policy, _, _ = build(small_config(), synthetic_root)
    assert policy.config.exploration_bank_size == len(synthetic_episodes)
    assert policy.config.input_features.keys() == {schema.OBS_STATE}  # labels are no inputs
    T = int((synthetic_episodes[3]["phases"] == 0).sum())
    assert int(policy.bank_lengths[3]) == T
    np.testing.assert_allclose(policy.bank_actions[3, :T].numpy(), synthetic_episodes[3]["actions"][:T])
    assert float(policy.bank_actions[3, T:].abs().sum()) == 0.0
    assert torch.all(policy.model.viapoint_scale > 0)


WINDOWS = {"episode_context": False}  # the window data path


@pytest.mark.parametrize("episode_context", [True, False])
def test_every_anchor_gives_the_same_pair(synthetic_root, episode_context):
    """Whichever frame LeRobot draws (window anchor or context frame), the model sees the same pair."""
    cfg = small_config(episode_context=episode_context)
    policy, pre, _ = build(cfg, synthetic_root)
    ds = windowed_dataset(cfg, synthetic_root)
    length = 16  # episode 0 has frames 0..15
    ep_first, ep_last = (
        policy._episodes(pre(batch_of(ds, [0]))),
        policy._episodes(pre(batch_of(ds, [length - 1]))),
    )
    for name in ("explore_obs", "explore_act", "explore_mask", "skill_prev", "skill_target", "skill_mask"):
        assert torch.equal(getattr(ep_first, name), getattr(ep_last, name)), name
    assert int(ep_first.explore_mask.sum()) == 6 and int(ep_first.skill_mask.sum()) == 10


def test_context_and_window_paths_give_the_same_pairs_and_loss(synthetic_root):
    """The episode context carries exactly what a whole-episode window does, standardised alike."""
    ctx_cfg, win_cfg = small_config(oracle_weight=1.0), small_config(oracle_weight=1.0, **WINDOWS)
    assert ctx_cfg.observation_delta_indices is None and ctx_cfg.drop_n_last_frames == 0
    ctx_policy, ctx_pre, _ = build(ctx_cfg, synthetic_root)
    win_policy, win_pre, _ = build(win_cfg, synthetic_root)
    win_policy.load_state_dict(ctx_policy.state_dict())
    frames = [0, 5, 17, 40, 100]  # frames of different episodes, exploration and skill alike
    ctx_batch = ctx_pre(batch_of(windowed_dataset(ctx_cfg, synthetic_root), frames))
    win_batch = win_pre(batch_of(windowed_dataset(win_cfg, synthetic_root), frames))
    assert schema.CONTEXT in ctx_batch and ctx_batch[schema.OBS_STATE].dim() == 2
    a, b = ctx_policy._episodes(ctx_batch), win_policy._episodes(win_batch)
    for name in ("explore_obs", "explore_act", "explore_mask", "skill_prev", "skill_target", "skill_mask"):
        torch.testing.assert_close(getattr(a, name), getattr(b, name), atol=1e-6, rtol=0, msg=name)
    ctx_policy.eval(), win_policy.eval()
    loss_a, info_a = ctx_policy.forward(ctx_batch)
    loss_b, info_b = win_policy.forward(win_batch)
    torch.testing.assert_close(loss_a, loss_b, atol=1e-5, rtol=0)
    assert info_a.keys() == info_b.keys() == {"nll", "length", "latent_mse"}


def test_context_path_needs_the_context_column(tmp_path, synthetic_episodes):
    root = tmp_path / "no_context"
    write_dataset(root, synthetic_episodes[:4], context_frames=None)
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    with pytest.raises(ValueError, match=re.escape("seq2seq-dataset add-context SRC --out DST")):
        make_policy(small_config(), ds_meta=meta)
    make_policy(small_config(**WINDOWS), ds_meta=meta)  # the window path reads it as it is


def test_padded_values_change_nothing(synthetic_root):
    cfg = small_config(oracle_weight=1.0, **WINDOWS)
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    batch = pre(batch_of(windowed_dataset(cfg, synthetic_root), [3, 30]))
    pad = batch["observation.state_is_pad"]
    assert bool(pad.any())
    garbage = dict(batch)
    noise = torch.randn_like(batch[schema.OBS_STATE]) * 1e3
    garbage[schema.OBS_STATE] = torch.where(pad.unsqueeze(-1), noise, batch[schema.OBS_STATE])
    garbage[schema.ACTION] = torch.where(
        pad.unsqueeze(-1), torch.randn_like(batch[schema.ACTION]), batch[schema.ACTION]
    )
    loss_a, info_a = policy.forward(batch)
    loss_b, info_b = policy.forward(garbage)
    assert torch.allclose(loss_a, loss_b, atol=1e-6), (info_a, info_b)
    assert torch.equal(policy.predict_action_chunk(batch), policy.predict_action_chunk(garbage))


def test_forward_does_not_mutate_the_batch(synthetic_root):
    cfg = small_config(oracle_weight=1.0)
    policy, pre, _ = build(cfg, synthetic_root)
    batch = pre(batch_of(windowed_dataset(cfg, synthetic_root), [1, 2]))
    before = {k: v.clone() for k, v in batch.items() if isinstance(v, torch.Tensor)}
    keys = set(batch)
    policy.forward(batch)
    policy.predict_action_chunk(batch)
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
def test_overfits_a_hidden_offset_task(backbone, steps, synthetic_root, synthetic_episodes):
    """The planned via-points must reproduce the skill that depends on the hidden offset."""
    torch.manual_seed(0)
    cfg = small_config(backbone=backbone, n_components=2)
    policy, pre, _ = build(cfg, synthetic_root)
    ds = windowed_dataset(cfg, synthetic_root)
    starts = np.cumsum([0] + [len(ep["actions"]) for ep in synthetic_episodes])[:-1]
    batch = pre(batch_of(ds, [int(s) for s in starts]))  # one window per episode
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    policy.train()
    for _ in range(steps):
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)  # as lerobot-train does
        opt.step()
    policy.eval()
    chunk = policy.predict_action_chunk(batch)  # (B, M, 6)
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


def _rollout(policy, pre, episodes, n_steps):
    """Feed the recorded observations of `episodes` step by step (an env stand-in)."""
    policy.reset()
    actions = []
    for t in range(n_steps):
        obs = torch.stack([torch.from_numpy(ep["states"][min(t, len(ep["states"]) - 1)]) for ep in episodes])
        batch = pre({schema.OBS_STATE: obs})
        actions.append(policy.select_action(batch))
    return torch.stack(actions, dim=1)  # (B, n_steps, 6)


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
        ({"oracle_weight": 1.0, "latent_dim": 8}, "Seq2SeqConfig.latent_dim=8 is invalid: expected 3"),
        ({"max_action_step": [0.1]}, "Seq2SeqConfig.max_action_step=[0.1] is invalid: expected 6 positive"),
        ({"anchor_frames": 4}, "Seq2SeqConfig.anchor_frames=4 is invalid: expected 0 with episode_context"),
    ],
)
def test_config_validation_names_field_value_and_allowed(overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Seq2SeqConfig(device="cpu", **overrides)


def test_dataset_missing_features_names_the_missing_keys(tmp_path):
    episodes = make_episodes(2, seed=1)
    root = tmp_path / "bad"
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    feats = schema.features(with_hidden_state=False, context_frames=None)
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


def test_anchor_frames_shrinks_the_window_and_keeps_the_pair(synthetic_root):
    full_cfg = small_config(**WINDOWS)
    short_cfg = small_config(anchor_frames=6, **WINDOWS)  # L = 20, episodes have 16 frames
    assert len(full_cfg.observation_delta_indices) == 39 and len(short_cfg.observation_delta_indices) == 25
    assert short_cfg.drop_n_last_frames == 14  # lerobot-train's sampler then anchors frames 0 and 1 only
    policy, pre, _ = build(short_cfg, synthetic_root)
    reference, _, _ = build(full_cfg, synthetic_root)
    ds_short, ds_full = (
        windowed_dataset(short_cfg, synthetic_root),
        windowed_dataset(full_cfg, synthetic_root),
    )
    ref = reference._episodes(pre(batch_of(ds_full, [0])))
    for anchor in (0, 1):
        ep = policy._episodes(pre(batch_of(ds_short, [anchor])))
        for name in ("explore_obs", "explore_act", "skill_prev", "skill_target", "skill_mask"):
            assert torch.equal(getattr(ep, name), getattr(ref, name)), (anchor, name)


def test_anchor_frames_too_small_for_the_episodes_is_refused(synthetic_root):
    with pytest.raises(
        ValueError, match=re.escape("has 16 frames, but with anchor_frames set, every episode needs")
    ):
        build(small_config(anchor_frames=2, **WINDOWS), synthetic_root)

"""Seq2SeqConfig.encoder_features: geometry features of the exploration, standardised per exploration step."""

from __future__ import annotations

import re

import pytest
import torch

from dataset_tools import schema
from lerobot_seq2seq import Seq2SeqConfig
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy, pose_features
from tests.policy.conftest import M_MAX, T_MAX, batch_of, build, small_config, training_dataset


def test_pose_features_are_the_pose_change_since_the_last_step_and_since_the_start():
    obs = torch.randn(2, 5, schema.STATE_DIM)
    pose = obs[..., schema.POSE_SLICE]
    inc, rel = pose_features(obs, ["pose_increment", "pose_from_start"]).split(6, dim=-1)
    torch.testing.assert_close(inc[:, 0], torch.zeros(2, 6))
    torch.testing.assert_close(inc[:, 1:], pose[:, 1:] - pose[:, :-1])
    torch.testing.assert_close(rel, pose - pose[:, :1])
    torch.testing.assert_close(inc.cumsum(dim=1), rel)  # the increments add up to the pose from the start


@pytest.mark.parametrize("floor", [[1e-4, 1e-3], [5e-3, 5e-2]])
def test_the_features_are_standardised_per_step_over_the_training_explorations(synthetic_root, floor):
    cfg = small_config(encoder_features=["pose_increment", "pose_from_start"], encoder_feature_floor=floor)
    policy, _, _ = build(cfg, synthetic_root)
    model, table = policy.model, policy._table
    assert table is not None
    f = pose_features(table.explore_obs, cfg.encoder_features)  # (E, T, 12)
    z = (f - model.feature_loc) / model.feature_scale  # what the encoder reads
    n = int(table.explore_len.min())
    assert n >= 3
    torch.testing.assert_close(z[:, :n].mean(dim=0), torch.zeros(n, 12), atol=1e-4, rtol=0)
    # Each step's scale is its std over episodes, or the floor (standardised units) where that is smaller.
    phys = torch.tensor([floor[0]] * 3 + [floor[1]] * 3)
    floor_units = (phys / policy.state_scale[6:12]).repeat(2)
    std = f[:, :n].std(dim=0, unbiased=False)  # (n, 12)
    torch.testing.assert_close(model.feature_scale[:n], std.maximum(floor_units), rtol=1e-4, atol=1e-7)
    assert bool((model.feature_scale[0] == floor_units).all())  # step 0: every increment and offset is 0
    # The encoder takes 18 + 12 + 6 channels (the default since 0.4.0), and the paper's tokens none of them.
    assert model.encoder.embed.in_features == schema.STATE_DIM + 12 + schema.ACTION_DIM
    default = Seq2SeqConfig()
    assert (default.encoder_features, default.encoder_feature_floor) == (
        ["pose_increment", "pose_from_start"],
        [5e-4, 3e-3],
    )
    plain, _, _ = build(small_config(encoder_features=[]), synthetic_root)
    assert plain.model.encoder.embed.in_features == schema.STATE_DIM + schema.ACTION_DIM
    assert not any("feature_" in k for k in plain.state_dict())  # old checkpoints load as they are


def test_the_encoder_reads_the_features(synthetic_root):
    """A pose change far below the pose's dataset-wide scale moves the belief through the features."""
    torch.manual_seed(0)
    cfg = small_config(encoder_features=["pose_increment"])
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    ep = policy._episodes(pre(batch_of(training_dataset(cfg, synthetic_root), [0])))
    z = policy.model.encode(ep.explore_obs, ep.explore_act)
    with torch.no_grad():  # silence the feature channels: the belief changes
        w = policy.model.encoder.embed.weight
        w[:, schema.STATE_DIM : schema.STATE_DIM + 6] = 0
    assert not torch.allclose(policy.model.encode(ep.explore_obs, ep.explore_act), z)


def test_save_load_keeps_the_feature_statistics(tmp_path, synthetic_root):
    cfg = small_config(encoder_features=["pose_increment"])
    policy, _, _ = build(cfg, synthetic_root)
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = Seq2SeqPolicy.from_pretrained(tmp_path / "ckpt")
    assert loaded.config.encoder_features == ["pose_increment"]
    torch.testing.assert_close(loaded.model.feature_loc, policy.model.feature_loc)
    torch.testing.assert_close(loaded.model.feature_scale, policy.model.feature_scale)
    assert loaded.model.feature_loc.shape == (T_MAX, 6) and M_MAX > 0


def test_a_floor_must_be_two_positive_numbers():
    with pytest.raises(ValueError, match=re.escape("Seq2SeqConfig.encoder_feature_floor=[0.001] is invalid")):
        Seq2SeqConfig(encoder_feature_floor=[0.001])


@pytest.mark.parametrize("value", [["velocity"], ["pose_increment", "pose_increment"]])
def test_unknown_or_repeated_features_are_refused(value):
    with pytest.raises(ValueError, match=re.escape(f"Seq2SeqConfig.encoder_features={value!r} is invalid")):
        Seq2SeqConfig(encoder_features=value)


def test_pose_from_contact_is_zero_before_the_first_touch_and_the_pose_change_since_it_after():
    from lerobot_seq2seq.modeling_seq2seq import ContactSpec

    T = 8
    obs = torch.zeros(2, T, schema.STATE_DIM)
    obs[..., schema.POSE_SLICE] = torch.randn(2, T, 6)
    scale = torch.tensor([2.0, 2.0, 2.0])  # N per standardised unit
    obs[0, 4:, 0] = 1.5  # 3 N on x from step 4: the first touch of episode 0
    obs[1, 2:, 2] = 0.5  # 1 N on z: below the 2 N threshold, never a touch
    obs[1, 6:, 2] = 2.0  # 4 N from step 6
    spec = ContactSpec(threshold=2.0, frames=2, force_scale=scale)
    f = pose_features(obs, ["pose_from_contact"], spec)
    pose = obs[..., schema.POSE_SLICE]
    torch.testing.assert_close(f[0, :4], torch.zeros(4, 6))
    torch.testing.assert_close(f[0, 4:], pose[0, 4:] - pose[0, 4])
    torch.testing.assert_close(f[1, :6], torch.zeros(6, 6))
    torch.testing.assert_close(f[1, 6:], pose[1, 6:] - pose[1, 6])
    # causal: what happens later never changes an earlier step's feature
    later = obs.clone()
    later[0, 6:, 0] = 9.0
    later[0, 6:, schema.POSE_SLICE] += 1.0
    torch.testing.assert_close(pose_features(later, ["pose_from_contact"], spec)[0, :6], f[0, :6])
    with pytest.raises(ValueError, match="contact threshold"):
        pose_features(obs, ["pose_from_contact"])


def test_a_policy_with_the_contact_feature_trains_and_plans(synthetic_root):
    cfg = small_config(  # the synthetic explorations touch at their third step: a one-reading start
        encoder_features=["pose_increment", "pose_from_start", "pose_from_contact"], wrench_reference_frames=1
    )
    policy, pre, _ = build(cfg, synthetic_root)
    assert policy.model.feature_loc.shape[-1] == 18
    table = policy._table
    assert table is not None
    # the synthetic explorations touch: the contact feature is zero early and moves after the touch
    f = pose_features(table.explore_obs, cfg.encoder_features, policy.model.contact_spec())[..., 12:]
    assert (f[:, 0] == 0).all() and f.abs().sum() > 0
    loss, _ = policy.forward(pre(batch_of(training_dataset(cfg, synthetic_root), [0, 1])))
    assert torch.isfinite(loss)
    with pytest.raises(ValueError, match="contact_threshold"):
        Seq2SeqConfig(contact_threshold=0.0)

"""BC-LSTM baseline: loss, masks, the recurrent state at inference matches the windowed forward, datasets
with and without the legacy episode copy."""

from __future__ import annotations

import logging

import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from dataset_tools import schema
from lerobot_seq2seq import BCLSTMConfig
from tests.policy.conftest import batch_of, training_dataset
from tests.policy.synthetic import make_episodes, write_dataset


def _build(root, **kw):
    cfg = BCLSTMConfig(device="cpu", history=16, dim_model=32, dropout=0.0, **kw)
    meta = LeRobotDatasetMetadata("local/synthetic", root=root)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    return cfg, policy, pre


@pytest.mark.slow
def test_loss_backward_and_labels_are_not_inputs(synthetic_root):
    cfg, policy, pre = _build(synthetic_root)
    assert set(cfg.input_features) == {schema.OBS_STATE}
    batch = pre(batch_of(training_dataset(cfg, synthetic_root), [0, 7, 20]))
    assert batch[schema.OBS_STATE].shape == (3, 16, schema.STATE_DIM)
    loss, info = policy.forward(batch)
    assert loss.dim() == 0 and set(info) == {"mse"}
    loss.backward()
    assert all(p.grad is not None for p in policy.parameters())


def test_padding_changes_nothing_and_inference_matches_training(synthetic_root):
    cfg, policy, pre = _build(synthetic_root)
    policy.eval()
    ds = training_dataset(cfg, synthetic_root)
    batch = pre(batch_of(ds, [5]))  # frame 5 of episode 0: 10 padded frames lead the window
    pad = batch[f"{schema.OBS_STATE}_is_pad"]
    assert int(pad.sum()) == 10
    garbage = dict(batch)
    garbage[schema.OBS_STATE] = torch.where(
        pad.unsqueeze(-1), torch.randn_like(batch[schema.OBS_STATE]), batch[schema.OBS_STATE]
    )
    with torch.no_grad():
        a = policy.model.last_output(batch[schema.OBS_STATE], pad)
        b = policy.model.last_output(garbage[schema.OBS_STATE], pad)
    assert torch.allclose(a, b)
    # Stepping the recurrent state over frames 0..5 gives the same action as the windowed forward.
    policy.reset()
    for t in range(6):
        step = policy.select_action({schema.OBS_STATE: batch[schema.OBS_STATE][:, 10 + t]})
    torch.testing.assert_close(step, a, atol=1e-5, rtol=1e-5)


@pytest.mark.slow
def test_trains_on_plain_datasets_and_warns_about_the_legacy_column(tmp_path, synthetic_root, caplog):
    """The plain dataset (no observation.context) trains; an old one with the column also does, with a
    warning that LeRobot reads it into every window."""
    assert schema.CONTEXT not in LeRobotDatasetMetadata("local/synthetic", root=synthetic_root).features
    with caplog.at_level(logging.WARNING):
        _build(synthetic_root)
    assert "legacy column" not in caplog.text
    old = tmp_path / "old"
    write_dataset(old, make_episodes(3, seed=4), context_frames=20)
    with caplog.at_level(logging.WARNING):
        cfg, policy, pre = _build(old)
    assert "legacy column observation.context" in caplog.text and "strip-context" in caplog.text
    assert schema.CONTEXT not in cfg.input_features
    loss, _ = policy.forward(pre(batch_of(training_dataset(cfg, old), [0, 20])))
    assert torch.isfinite(loss)

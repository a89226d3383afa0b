"""Seq2SeqPolicy.set_ensemble: plans averaged over members (issue 26's decoding lever)."""

from __future__ import annotations

import re

import pytest
import torch

from tests.policy.conftest import batch_of, build, small_config, training_dataset


def _members(synthetic_root, n):
    policies = []
    for seed in range(n):
        torch.manual_seed(seed)  # another initialisation per member, like another training seed
        policy, pre, _ = build(small_config(), synthetic_root)
        policy.eval()
        policies.append(policy)
    return policies, pre


@pytest.mark.slow
def test_the_ensemble_plans_the_mean_of_its_members_plans(synthetic_root):
    (a, b, c), pre = _members(synthetic_root, 3)
    ep = a._episodes(pre(batch_of(training_dataset(a.config, synthetic_root), [0, 20, 40])))
    args = (ep.explore_obs, ep.explore_act, ep.explore_lengths)
    plans = [p.plan_from_exploration(*args) for p in (a, b, c)]
    alone = plans[0]
    a.set_ensemble([b, c])
    vp, n = a.plan_from_exploration(*args)
    torch.testing.assert_close(vp, torch.stack([p[0] for p in plans]).mean(dim=0))
    torch.testing.assert_close(n, torch.stack([p[1] for p in plans]).median(dim=0).values)
    assert not torch.allclose(vp, alone[0])  # the members differ, so the ensemble changes the plan
    assert not any(k.startswith("ensemble") for k in a.state_dict())  # members are never saved with it
    a.set_ensemble([])
    torch.testing.assert_close(a.plan_from_exploration(*args)[0], alone[0])  # back to its own plan


def test_members_trained_on_another_dataset_are_refused(synthetic_root, distinct_root):
    (a,), _ = _members(synthetic_root, 1)
    other, _, _ = build(small_config(), distinct_root)
    other.state_loc.add_(1.0)  # another dataset's statistics
    with pytest.raises(ValueError, match=re.escape("a member standardises observation.state differently")):
        a.set_ensemble([other])

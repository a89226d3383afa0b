"""Experts: interface, exploration touches the door, oracle skill opens it, episode records."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from sim_envs.base_env import ACTION_HIGH
from sim_envs.experts import (
    DoorSkillExpert,
    EpisodeRecord,
    Expert,
    ExplorationExpert,
    actions_to,
    run_expert_episode,
)
from sim_envs.experts.door_skill import MAX_SKILL_STEPS
from sim_envs.experts.exploration import MAX_EXPLORATION_STEPS
from sim_envs.tasks.door_open import NOMINAL_CABIN, DoorOpenEnv

TOUCH_FORCE = 5.0  # N


def test_experts_follow_protocol() -> None:
    assert isinstance(ExplorationExpert(), Expert) and isinstance(DoorSkillExpert(), Expert)


def test_actions_to_lands_on_waypoints() -> None:
    start = np.zeros(6)
    wps = [np.r_[0.1, -0.05, 0.0, 0, 0, 0], np.r_[0.1, 0.2, 0.03, 0, 0, 0.1]]
    acts = actions_to(start, wps, ACTION_HIGH.astype(np.float64))
    assert np.all(np.abs(np.array(acts)) <= ACTION_HIGH + 1e-12)
    np.testing.assert_allclose(np.sum(acts, axis=0), wps[-1], atol=1e-12)


def test_exploration_is_blind_to_hidden_state(env: DoorOpenEnv) -> None:
    plans = []
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        ex = ExplorationExpert()
        ex.reset(obs, info, np.random.default_rng(123))
        plans.append(ex.plan)
    np.testing.assert_array_equal(plans[0], plans[1])  # same rng, different cabin -> same actions
    assert len(plans[0]) <= MAX_EXPLORATION_STEPS


@pytest.mark.parametrize("seed", [0, 11, 23])
def test_exploration_touches_the_door(env: DoorOpenEnv, seed: int) -> None:
    rec = run_expert_episode(env, seed, skill=DoorSkillExpert())
    explore = rec.phases == 0.0
    assert 0 < explore.sum() <= MAX_EXPLORATION_STEPS
    assert rec.contact_force[explore].max() > TOUCH_FORCE
    assert np.abs(rec.states[explore, :3]).max() > TOUCH_FORCE


def test_exploration_contacts_depend_on_hidden_state(env: DoorOpenEnv) -> None:
    ends = [run_expert_episode(env, s).states[29, 6:8] for s in (0, 1, 2)]
    assert min(np.linalg.norm(ends[i] - ends[j]) for i, j in ((0, 1), (0, 2), (1, 2))) > 0.005


def test_skill_expert_succeeds_on_seeded_set(env: DoorOpenEnv) -> None:
    results = [run_expert_episode(env, seed) for seed in range(100, 106)]
    failures = [(r.seed, r.hidden_state, r.metrics["hinge_angle"].max()) for r in results if not r.success]
    assert not failures, failures
    for r in results:
        assert int((r.phases == 1.0).sum()) <= MAX_SKILL_STEPS


def test_blind_skill_fails_often(env: DoorOpenEnv) -> None:
    blind = DoorSkillExpert(assumed_hidden_state=NOMINAL_CABIN)
    successes = [run_expert_episode(env, seed, skill=blind).success for seed in range(200, 210)]
    assert sum(successes) <= 5


def test_episode_record_layout(env: DoorOpenEnv) -> None:
    rec = run_expert_episode(env, 5)
    assert isinstance(rec, EpisodeRecord)
    t = len(rec)
    assert rec.states.shape == (t, 18) and rec.states.dtype == np.float32
    assert rec.actions.shape == (t, 6) and rec.actions.dtype == np.float32
    assert rec.phases.shape == (t,) and rec.phases.dtype == np.float32
    assert set(rec.metrics) == {"hinge_angle"} and rec.metrics["hinge_angle"].shape == (t,)
    assert rec.contact_force.shape == (t,)
    assert rec.hidden_state.shape == (3,) and rec.hidden_state.dtype == np.float32
    assert rec.seed == 5 and rec.success
    # exploration first, then skill, both non-empty
    assert rec.phases[0] == 0.0 and rec.phases[-1] == 1.0 and np.all(np.diff(rec.phases) >= 0)
    # frame t = observation before action t: replaying the actions reproduces the states
    obs, info = env.reset(seed=5)
    np.testing.assert_array_equal(obs, rec.states[0])
    np.testing.assert_array_equal(info["hidden_state"], rec.hidden_state)
    for k in range(t - 1):
        obs, *_ = env.step(rec.actions[k])
        np.testing.assert_array_equal(obs, rec.states[k + 1])
    # the recorded actions are the applied ones and add up to the target
    np.testing.assert_allclose(env.target_pose - rec.states[0, 6:12], rec.actions[:-1].sum(0), atol=1e-5)


def test_play_expert_stops_where_asked_and_the_record_ends_where_the_env_is() -> None:
    from sim_envs.experts.episode import Step, play_expert

    env = DoorOpenEnv(reward_type="sparse")
    obs, info = env.reset(seed=4)
    steps: list[Step] = []

    def stop_at_five(step: Step) -> bool:
        steps.append(step)
        return len(steps) == 5

    played = play_expert(env, ExplorationExpert(), obs, info, np.random.default_rng(0), 50, stop_at_five)
    assert (
        played.steps == 5 and played.obs is steps[-1].obs and not (played.terminated or played.truncated)
    )  # on_step said stop at step 5
    obs, info = env.reset(seed=4)
    assert play_expert(env, ExplorationExpert(), obs, info, np.random.default_rng(0), 3).steps == 3

    class LastObs(gym.Wrapper):
        def step(self, action: np.ndarray) -> Any:
            out = self.env.step(action)
            self.last = out[0]
            return out

    wrapped = LastObs(env)
    rec = run_expert_episode(wrapped, 4)
    assert rec.success and rec.terminated and len(rec.rewards) == len(rec)
    np.testing.assert_array_equal(rec.rewards, np.r_[np.zeros(len(rec) - 1), 1.0])  # sparse: 1 at success
    np.testing.assert_array_equal(rec.final_state, wrapped.last)

"""The start-state curriculum of the RL baselines (RLConfig.curriculum_steps, envs.AgentObservation): its
schedule, what an explored start with a skill prefix plays, and a short SAC-MDP run that uses it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lerobot_seq2seq.baselines.config import RLConfig
from lerobot_seq2seq.baselines.envs import make_train_env
from lerobot_seq2seq.baselines.features import agent_features
from lerobot_seq2seq.baselines.resume import check_resumable
from lerobot_seq2seq.baselines.train import train


def test_the_prefix_falls_linearly_to_zero_and_is_off_by_default() -> None:
    cfg = RLConfig(method="sac_mdp", curriculum_steps=100_000, curriculum_prefix=24)
    assert [cfg.skill_prefix_at(s) for s in (0, 25_000, 50_000, 100_000, 150_000)] == [24, 18, 12, 0, 0]
    assert RLConfig(method="sac_mdp").skill_prefix_at(0) == 0


def test_a_curriculum_needs_the_explored_start() -> None:
    with pytest.raises(ValueError, match=r"curriculum_steps=1000 needs start 'explored'.*got start 'home'"):
        RLConfig(method="rmf_sac", curriculum_steps=1000)
    RLConfig(method="rmf_sac", curriculum_steps=1000, start="explored")  # a recurrent agent may use it too


def _expected_prefix(seed: int, k_max: int) -> tuple[int, np.ndarray | None]:
    """k the reset draws and the features after playing k skill-expert steps, computed by hand."""
    import sim_envs
    from sim_envs.experts.episode import play_expert

    spec = sim_envs.get_task("door_open")
    env = spec.make_env(reward_type="dense")
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 7])
    played = play_expert(env, spec.make_exploration(), obs, info, rng, 10**9)
    k = int(rng.integers(0, k_max + 1))
    skill = play_expert(env, spec.make_skill(), played.obs, played.info, rng, k)
    if skill.terminated:
        return k, None
    state = np.asarray(skill.obs, dtype=np.float32)
    return k, agent_features(state, skill.info, True, spec.hidden_low, spec.hidden_high)


def test_an_explored_start_plays_k_steps_of_the_skill_expert() -> None:
    env = make_train_env("door_open", oracle=True, start="explored")
    plain, _ = env.reset(seed=5)
    env.skill_prefix_max = 20
    for seed in (5, 6, 7):
        k, expected = _expected_prefix(seed, 20)
        before = env.prefix_steps
        feats, _ = env.reset(seed=seed)
        assert env.prefix_steps - before == k
        np.testing.assert_array_equal(feats, expected)
    env.skill_prefix_max = 0
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(again, plain)  # K = 0: the plain explored start, bit for bit


def test_a_prefix_that_finishes_the_task_is_dropped() -> None:
    seed = next(s for s in range(100) if _expected_prefix(s, 80)[0] >= 45)  # every door skill succeeds by 39
    env = make_train_env("door_open", oracle=True, start="explored")
    plain, _ = env.reset(seed=seed)
    env.skill_prefix_max = 80
    feats, info = env.reset(seed=seed)
    assert env.prefix_steps > 0 and not info["is_success"]
    np.testing.assert_array_equal(feats, plain)


@pytest.mark.slow
def test_sac_mdp_trains_with_a_curriculum_and_logs_it(tmp_path: Path) -> None:
    cfg = RLConfig(
        method="sac_mdp", output_dir=str(tmp_path / "run"), total_steps=200, learning_starts=100,
        eval_every=100, eval_episodes=1, final_episodes=1, eval_envs=1, batch_size=32, hidden=32,
        updates_per_step=0.1, buffer_size=5_000, curriculum_steps=200, curriculum_prefix=10,
    )  # fmt: skip
    assert train(cfg)["interaction_steps"] == 200
    lines = [json.loads(s) for s in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [ln["skill_prefix_max"] for ln in lines] == [10, 5]
    assert sum(ln["expert_prefix_steps"] for ln in lines) > 0  # episodes of <= 70 agent steps: 3+ starts


def test_a_run_saved_before_the_curriculum_existed_still_resumes(tmp_path: Path) -> None:
    cfg = RLConfig(method="sac_mdp", output_dir=str(tmp_path))
    saved = {k: v for k, v in json.loads(json.dumps(cfg.__dict__)).items() if not k.startswith("curriculum")}
    (tmp_path / "run.json").write_text(json.dumps(saved))
    (tmp_path / "resume").mkdir()
    (tmp_path / "resume" / "resume.json").write_text(json.dumps({"interaction_steps": 0}))
    check_resumable(tmp_path, cfg)  # the absent fields read as their defaults (off)
    with pytest.raises(ValueError, match="curriculum_steps: run 0, now 10"):
        check_resumable(tmp_path, RLConfig(method="sac_mdp", output_dir=str(tmp_path), curriculum_steps=10))

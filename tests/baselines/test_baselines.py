"""The RL baselines end to end on CPU (a few hundred steps each), their checkpoints (reload -> same
actions, evaluated by seq2seq-eval), and the pieces they are built from."""

from __future__ import annotations

import json
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_seq2seq.baselines import cli
from lerobot_seq2seq.baselines.config import METHODS, RLConfig
from lerobot_seq2seq.baselines.curves import read_curve
from lerobot_seq2seq.baselines.demos import expert_demos
from lerobot_seq2seq.baselines.policy import RLPolicy, load_agent
from lerobot_seq2seq.baselines.replay import EpisodeReplay, concat
from lerobot_seq2seq.baselines.sac_mdp import train_frequency
from lerobot_seq2seq.baselines.train import build_agent, train
from lerobot_seq2seq.harness import evaluation
from lerobot_seq2seq.scripts import eval as ev

TINY = dict(
    total_steps=240, learning_starts=120, eval_every=120, eval_episodes=2, final_episodes=2, eval_envs=2,
    demos=2, batch_size=32, batch_episodes=4, hidden=32, rnn_hidden=16, updates_per_step=0.1,
    buffer_size=20_000,
)  # fmt: skip


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every method trained for 240 steps (updates from step 120), one folder each."""
    root = tmp_path_factory.mktemp("rl")
    out = {}
    for method in METHODS:
        cfg = RLConfig(method=method, output_dir=str(root / method), **TINY)
        summary = train(cfg)
        assert summary["interaction_steps"] == 240
        assert summary["updates"] >= 10, summary
        out[method] = root / method
    return out


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.slow
def test_each_baseline_trains_end_to_end(runs: dict[str, Path], method: str) -> None:
    run = runs[method]
    curve = read_curve(run / "curve.csv")
    assert [p.interaction_steps for p in curve] == [120, 240]
    assert all(p.episodes == 2 and 0.0 <= p.ci95_low <= p.success_rate <= p.ci95_high for p in curve)
    final = json.loads((run / "final_eval" / "eval_info.json").read_text())
    assert final["summary"]["n_episodes"] == 2
    assert final["seeds"]["first"] == 1_000_000 + 10_000  # the final evaluation's own held-out seeds
    meta = json.loads((run / "checkpoint" / "rl_agent.json").read_text())
    assert meta["method"] == method and meta["interaction_steps"] == 240
    losses = [json.loads(line)["losses"] for line in (run / "log.jsonl").read_text().splitlines()]
    if METHODS[method].recurrent:
        assert np.isfinite(losses[-1]["critic"]) and np.isfinite(losses[-1]["actor"])
        if METHODS[method].bc:
            assert "bc" in losses[-1]


def _inputs(d: int, steps: int, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(steps, n, d)).astype(np.float32)  # (T, B, D)


@pytest.mark.parametrize("method", ["rmf_sac", "rmf_td3", "sqil"])
def test_recurrent_checkpoint_reloads_with_the_same_actions(runs: dict[str, Path], method: str) -> None:
    cfg = replace(RLConfig(**json.loads((runs[method] / "run.json").read_text())), total_steps=240)
    agent = load_agent(runs[method] / "checkpoint")
    again = load_agent(runs[method] / "checkpoint")
    x = _inputs(24, 6, 3)
    m1, m2 = agent.initial_memory(3), again.initial_memory(3)
    seq = []
    for t in range(6):
        a1, m1 = agent.step(x[t], m1)
        a2, m2 = again.step(x[t], m2)
        np.testing.assert_array_equal(a1, a2)
        seq.append(a1)
    # the step-by-step memory equals the whole-sequence encoder the agent trains with
    from safetensors.torch import load_file

    from lerobot_seq2seq.baselines.recurrent import build_actor

    actor = build_actor(cfg, 24)
    w = load_file(str(runs[method] / "checkpoint" / "agent.safetensors"))
    actor.load_state_dict({k.removeprefix("actor."): v for k, v in w.items() if k.startswith("actor.")})
    with torch.no_grad():
        h, _ = actor.encoder(torch.from_numpy(x.transpose(1, 0, 2)))  # (B, T, H)
        whole = actor.mean_action(h).numpy()  # (B, T, A)
    np.testing.assert_allclose(np.stack(seq, 1), whole, atol=1e-5)
    assert np.abs(whole).max() <= 1.0
    assert not np.allclose(whole[:, 0], whole[:, -1])  # the memory changes the action


def test_sac_mdp_checkpoint_reloads_with_the_same_actions(runs: dict[str, Path]) -> None:
    from stable_baselines3 import SAC

    agent = load_agent(runs["sac_mdp"] / "checkpoint")
    x = _inputs(21, 1, 5)[0]
    a1, _ = agent.step(x, None)
    a2, _ = SAC.load(runs["sac_mdp"] / "checkpoint" / "sb3_sac.zip", device="cpu").predict(
        x, deterministic=True
    )
    np.testing.assert_array_equal(a1, a2)
    assert a1.shape == (5, 6) and np.abs(a1).max() <= 1.0


@pytest.mark.parametrize("method", ["sac_mdp", "rmf_il_td3"])
@pytest.mark.slow
def test_seq2seq_eval_runs_an_rl_checkpoint(runs: dict[str, Path], method: str, tmp_path: Path) -> None:
    ckpt = runs[method] / "checkpoint"
    code = ev.main(["--policy.path", str(ckpt), "--env", "door_open", "--episodes", "2", "--n-envs", "2",
                    "--output-dir", str(tmp_path), "--no-progress"])  # fmt: skip
    assert code == 0
    out = json.loads((tmp_path / "eval_info.json").read_text())
    assert out["config"]["policy"].startswith(METHODS[method].label)
    # the same episodes as the run's final evaluation at the same seeds
    direct = evaluation.evaluate(
        evaluation.EvalConfig(policy_path=str(ckpt), episodes=2, n_envs=2, seed=10_000, progress=False),
    )
    final = json.loads((runs[method] / "final_eval" / "eval_info.json").read_text())
    assert [e["steps"] for e in direct["episodes"]] == [e["steps"] for e in final["episodes"]]


def test_seq2seq_eval_refuses_an_rl_checkpoint_of_another_task(runs: dict[str, Path], capsys) -> None:
    ckpt = str(runs["rmf_sac"] / "checkpoint")
    code = ev.main(["--policy.path", ckpt, "--env", "snap_on", "--episodes", "1", "--no-progress"])
    assert code == ev.EXIT_INVALID
    assert "the agent was trained on 'door_open', not on 'snap_on'" in capsys.readouterr().err


def test_explored_start_plays_the_exploration_like_the_harness(runs: dict[str, Path]) -> None:
    """SAC-MDP acts after the scripted exploration: its first 30 actions are the exploration expert's."""
    import sim_envs

    policy = RLPolicy(load_agent(runs["sac_mdp"] / "checkpoint"))
    spec = sim_envs.get_task("door_open")
    env = spec.make_env()
    obs, info = env.reset(seed=11)
    policy.reset([11], obs[None], [info])
    expert = spec.make_exploration()
    expert.reset(obs, info, np.random.default_rng([11, 7]))
    for _ in range(len(expert.plan)):
        a = policy.act(obs[None], [info])[0]
        np.testing.assert_array_equal(a, expert.act(obs, info))
        obs, _, _, _, info = env.step(a)
    assert expert.done


def test_demos_are_successful_expert_episodes_with_env_rewards() -> None:
    demos = expert_demos("door_open", 2, seed=0, reward_type="dense")
    assert len(demos) == 2
    n = int(demos.lengths[0])
    assert demos.terminals[0, n - 1] == 1.0 and demos.terminals[0, : n - 1].sum() == 0  # ended by success
    assert demos.rewards[0, n - 1] > 0.9 and demos.rewards[0, : n - 1].max() <= 0.0
    assert np.abs(demos.actions[0, :n]).max() <= 1.0
    # the recurrent input carries the previous applied action (its last 6 entries)
    np.testing.assert_allclose(demos.obs[0, 1 : n + 1, 18:], demos.actions[0, :n], atol=1e-6)


def test_replay_masks_and_concat() -> None:
    r = EpisodeReplay(capacity=2, max_steps=5, obs_dim=2, action_dim=1)
    r.add(np.ones((4, 2)), np.ones((3, 1)), np.ones(3), terminated=True)
    r.add(2 * np.ones((6, 2)), 2 * np.ones((5, 1)), np.zeros(5), terminated=False)
    b = r.sample(np.random.default_rng(0), 8)
    assert b.obs.shape[1] == b.actions.shape[1] + 1
    for i in range(8):
        n = int(b.mask[i].sum())
        assert n in (3, 5)
        assert b.terminals[i].sum() == (1.0 if n == 3 else 0.0)
    r.add(3 * np.ones((2, 2)), 3 * np.ones((1, 1)), np.ones(1), terminated=True)  # replaces the oldest
    assert len(r) == 2 and set(r.lengths.tolist()) == {1, 5}
    c = concat(r.sample(np.random.default_rng(1), 2), r.sample(np.random.default_rng(2), 3, demo=True))
    assert c.obs.shape[0] == 5 and c.demo.tolist() == [0, 0, 1, 1, 1]
    with pytest.raises(ValueError, match=re.escape("expected n + 1, n and n rows with 1 <= n <= 5")):
        r.add(np.ones((3, 2)), np.ones((3, 1)), np.ones(3), terminated=False)


def test_config_collects_every_problem() -> None:
    with pytest.raises(ValueError) as exc:
        RLConfig(method="ppo", total_steps=0, gamma=1.5, reward_type="shaped")
    msg = str(exc.value)
    for part in ("method='ppo'", "total_steps=0, expected >= 1", "gamma=1.5", "reward_type='shaped'"):
        assert part in msg
    with pytest.raises(ValueError, match="learns from demonstrations: demos=0"):
        RLConfig(method="sqil", demos=0)
    with pytest.raises(ValueError, match="task='door', expected one of door_open, snap_on"):
        RLConfig(method="sac_mdp", task="door")


def test_the_cli_refuses_an_unknown_task_without_writing_the_run(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert cli.main(["train", "--method", "sac_mdp", "--task", "door", "--output-dir", str(out)]) == 1
    assert "task='door', expected one of door_open, snap_on" in capsys.readouterr().err
    assert not out.exists()


def test_sac_mdp_without_stable_baselines3_names_the_extra_and_writes_nothing(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # what the import meets when not installed
    out = tmp_path / "run"
    argv = ["train", "--method", "sac_mdp", "--task", "door_open", "--output-dir", str(out)]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert "the sac_mdp baseline needs stable_baselines3" in err and "'lerobot_policy_seq2seq[rl]'" in err
    assert not out.exists()


def test_update_to_data_ratio_maps_to_sb3_frequencies() -> None:
    assert train_frequency(1.0, 1) == (1, 1)
    assert train_frequency(0.25, 1) == (4, 1)
    assert train_frequency(0.5, 4) == (1, 2)
    assert train_frequency(0.1, 2) == (5, 1)


@pytest.mark.slow
def test_bc_term_pulls_the_actor_towards_the_demonstrations() -> None:
    """A dominant BC term (weight 100 against Q values near 0, no Q-filter) must make the actor imitate the
    demonstrations: this fails if the BC term or its masking is broken."""
    cfg = RLConfig(method="rmf_il_td3", demos=2, batch_episodes=4, hidden=64, rnn_hidden=32, lr=3e-3,
                   bc_weight=100.0, q_filter=False, learning_starts=0, policy_delay=1)  # fmt: skip
    agent = build_agent(cfg)
    agent.learn(100)  # fills the agent replay
    demos = agent.demos
    n = int(demos.lengths[0])
    obs = torch.from_numpy(demos.obs[:1, :n])
    target = torch.from_numpy(demos.actions[:1, :n])

    def error() -> float:
        with torch.no_grad():
            h, _ = agent.actor.encoder(obs)
            return float(((agent.actor.mean_action(h) - target) ** 2).sum(-1).mean())

    before = error()
    for _ in range(60):
        agent.update()
    assert error() < 0.5 * before


def test_record_with_the_agent_as_skill_expert(runs: dict[str, Path], tmp_path: Path) -> None:
    """seq2seq-rl record: exploration by the task's expert, then the SAC-MDP agent's skill, into a dataset."""
    from dataset_tools.reader import read_episodes
    from lerobot_seq2seq.baselines.cli import main, record_with_agent
    from lerobot_seq2seq.baselines.policy import RLSkillExpert

    root = record_with_agent(runs["sac_mdp"] / "checkpoint", 1, tmp_path / "ds", seed=3, keep_failed=True)
    (ep,) = read_episodes(root)
    assert ep.seed == 3 and 0 < ep.n_exploration < len(ep)
    # the skill frames are the agent's actions (applied, i.e. clipped: the agent stays within the bounds)
    import sim_envs

    spec = sim_envs.get_task("door_open")
    env = spec.make_env()
    obs, info = env.reset(seed=3)
    explore = spec.make_exploration()
    explore.reset(obs, info, np.random.default_rng([3, 7]))
    while not explore.done:
        obs, _, _, _, info = env.step(explore.act(obs, info))
    skill = RLSkillExpert(load_agent(runs["sac_mdp"] / "checkpoint"))
    skill.reset(obs, info, np.random.default_rng(0))
    np.testing.assert_allclose(ep.actions[ep.n_exploration], skill.act(obs, info), atol=1e-6)
    assert (
        main(["record", "--checkpoint", str(runs["rmf_sac"] / "checkpoint"), "--root", str(tmp_path / "x")])
        == 1
    )


def test_the_cli_takes_the_flag_names_of_the_other_commands() -> None:
    """--env and --policy.path as in seq2seq-eval; the older --task and --checkpoint stay accepted."""
    p = cli.build_parser()
    assert p.parse_args(["train", "--method", "sac_mdp", "--env", "snap_on"]).task == "snap_on"
    assert p.parse_args(["train", "--method", "sac_mdp", "--task", "snap_on"]).task == "snap_on"
    for flag in ("--policy.path", "--checkpoint"):
        assert p.parse_args(["evaluate", flag, "ckpt"]).checkpoint == "ckpt"
        assert p.parse_args(["record", flag, "ckpt", "--root", "r"]).checkpoint == "ckpt"

"""Resumable RL runs: a run stopped after an evaluation (or killed during one) goes on from its resume state
to the same end as far as the curve, log, checkpoint and counters go; the state restores the agent exactly;
a resume that cannot be right is refused, saying why."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_seq2seq.baselines import cli
from lerobot_seq2seq.baselines import train as train_mod
from lerobot_seq2seq.baselines.config import RLConfig
from lerobot_seq2seq.baselines.curves import read_curve
from lerobot_seq2seq.baselines.resume import RESUME_DIR, resume_env_seed
from lerobot_seq2seq.baselines.train import build_agent, resume_config, train

TINY = dict(
    total_steps=120, learning_starts=60, eval_every=120, eval_episodes=2, final_episodes=2, eval_envs=2,
    demos=2, batch_size=32, batch_episodes=4, hidden=32, rnn_hidden=16, updates_per_step=0.1,
    buffer_size=20_000,
)  # fmt: skip


def _weights(agent: object) -> dict[str, torch.Tensor]:
    from lerobot_seq2seq.baselines.sac_mdp import SB3SacAgent

    if isinstance(agent, SB3SacAgent):
        return dict(agent.model.policy.state_dict())
    return agent.state_dict()  # type: ignore[attr-defined]


def _checkpoint_weights(folder: Path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    from lerobot_seq2seq.baselines.policy import WEIGHTS
    from lerobot_seq2seq.baselines.sac_mdp import load_sb3

    if (folder / WEIGHTS).is_file():
        return load_file(str(folder / WEIGHTS))
    return dict(load_sb3(folder).policy.state_dict())


@pytest.mark.parametrize("method", ["sac_mdp", "rmf_il_sac"])
@pytest.mark.slow
def test_a_run_goes_on_from_its_resume_state(method: str, tmp_path: Path) -> None:
    cfg = RLConfig(method=method, output_dir=str(tmp_path / method), **TINY)  # type: ignore[arg-type]
    train(cfg)
    run = Path(cfg.output_dir)
    marker = json.loads((run / RESUME_DIR / "resume.json").read_text())
    assert marker["interaction_steps"] == 120 and marker["wall_s"] > 0

    # the state restores the agent as it was at 120 steps: weights, counters, replay
    first = build_agent(cfg)
    train_mod.load_resume(run, first, cfg)
    ckpt_weights, restored = _checkpoint_weights(run / "checkpoint"), _weights(first)
    assert ckpt_weights.keys() == restored.keys()
    for k, v in restored.items():
        torch.testing.assert_close(v, ckpt_weights[k], rtol=0, atol=0)
    assert first.steps == 120 and train_mod._updates(first) > 0
    replay = first.model.replay_buffer.size() if method == "sac_mdp" else len(first.replay)
    assert replay > 0

    summary = train(resume_config(run, total_steps=240), resume=True)
    assert summary["resumed"] and summary["interaction_steps"] == 240
    assert [p.interaction_steps for p in read_curve(run / "curve.csv")] == [120, 240]
    log = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    assert [x["interaction_steps"] for x in log] == [120, 240]
    assert log[1]["updates"] > log[0]["updates"] and log[1]["wall_s"] > log[0]["wall_s"]
    meta = json.loads((run / "checkpoint" / "rl_agent.json").read_text())
    assert meta["interaction_steps"] == 240


@pytest.mark.slow
def test_a_run_killed_during_an_evaluation_resumes_from_the_one_before(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = RLConfig(method="rmf_sac", output_dir=str(tmp_path / "run"), **{**TINY, "total_steps": 240})  # type: ignore[arg-type]
    real = train_mod.evaluate_checkpoint
    calls = []

    def killed_on_the_second(*args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(train_mod, "evaluate_checkpoint", killed_on_the_second)
    with pytest.raises(KeyboardInterrupt):
        train(cfg)
    monkeypatch.setattr(train_mod, "evaluate_checkpoint", real)
    run = Path(cfg.output_dir)
    # the checkpoint of 240 steps was written, its evaluation was not: the resume state is 120's
    assert json.loads((run / "checkpoint" / "rl_agent.json").read_text())["interaction_steps"] == 240
    assert json.loads((run / RESUME_DIR / "resume.json").read_text())["interaction_steps"] == 120
    with (run / "log.jsonl").open("a") as f:  # a row past the resume state (killed after writing it)
        f.write(json.dumps({"interaction_steps": 240, "stale": True}) + "\n")
    assert cli.main(["resume", "--output-dir", str(run)]) == 0
    assert [p.interaction_steps for p in read_curve(run / "curve.csv")] == [120, 240]
    log = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    assert [x["interaction_steps"] for x in log] == [120, 240] and "stale" not in log[1]
    assert (run / "final_eval" / "eval_info.json").is_file()


@pytest.mark.slow
def test_resume_refuses_what_cannot_be_right(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = RLConfig(method="rmf_td3", output_dir=str(tmp_path / "run"), **TINY)  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError, match="holds no resume state"):
        train(cfg, resume=True)
    train(cfg)
    with pytest.raises(FileExistsError, match="seq2seq-rl resume"):
        train(cfg)
    with pytest.raises(ValueError, match=r"gamma: run 0.99, now 0.9; lr: run 0.0003, now 0.001"):
        train(replace(cfg, lr=1e-3, gamma=0.9, total_steps=240), resume=True)
    with pytest.raises(ValueError, match="already at 120"):
        train(replace(cfg, total_steps=60), resume=True)
    assert cli.main(["resume", "--output-dir", str(tmp_path / "nothing")]) == 1
    assert "run.json not found" in capsys.readouterr().err


def test_resume_seeds_are_reproducible_and_below_the_evaluation_seeds() -> None:
    seeds = [resume_env_seed(s, n) for s in range(5) for n in (10_000, 20_000)]
    assert seeds == [resume_env_seed(s, n) for s in range(5) for n in (10_000, 20_000)]
    assert len(set(seeds)) == len(seeds) and max(seeds) < 1_000_000
    assert np.all(np.asarray(seeds) >= 0)

"""Model cards: every saved checkpoint carries README.md (paper, task, dataset, config); seq2seq-eval adds its
result (one row per setting, replaced on re-evaluation); the card round-trips through huggingface_hub."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import draccus
import numpy as np
import pytest
from huggingface_hub import ModelCard, is_offline_mode
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

import lerobot_policy_seq2seq  # noqa: F401  registers the policy types and the env configs
from dataset_tools.record import record
from lerobot_seq2seq import Seq2SeqConfig
from lerobot_seq2seq import model_card as mc
from lerobot_seq2seq.configuration_bc_lstm import BCLSTMConfig
from lerobot_seq2seq.harness import evaluation, rollout
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from lerobot_seq2seq.scripts import eval as ev
from lerobot_seq2seq.scripts.stats import SuccessRate
from tests.policy.conftest import build

REPO = Path(__file__).resolve().parents[2]
TRAIN_CONFIG = {  # what lerobot-train writes beside the weights (the fields the card reads)
    "dataset": {"repo_id": "local/door", "root": None, "episodes": None, "eval_split": 0.0},
    "steps": 1500,
    "batch_size": 32,
    "seed": 1000,
    "optimizer": {"type": "adamw", "lr": 0.001},
}


@pytest.fixture(scope="module")
def door_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record("door_open", 2, tmp_path_factory.mktemp("card") / "door", seed=0, progress=False)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory, door_root: Path) -> Path:
    """A small Seq2Seq checkpoint saved the LeRobot way (make_policy from the dataset, save_pretrained)."""
    cfg = Seq2SeqConfig(device="cpu", dim_model=32, dim_feedforward=64, dropout=0.0)
    meta = LeRobotDatasetMetadata("local/door", root=door_root)
    policy = make_policy(cfg, ds_meta=meta)
    out = tmp_path_factory.mktemp("ckpt") / "pretrained_model"
    policy.save_pretrained(out)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    return out


def _copy(checkpoint: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "pretrained_model"
    shutil.copytree(checkpoint, dst)
    return dst


def _eval_out(
    successes: int, n: int = 10, randomize: str = "off", zero_wrench: bool = False
) -> dict[str, Any]:
    """The parts of seq2seq-eval's output the card reads."""
    sr = SuccessRate.of(successes, n)
    return {
        "config": {"env": "door_open", "seed": 0, "randomize": randomize, "zero_wrench": zero_wrench,
                   "hidden_state": None},
        "seeds": {"first": 1_000_000, "last": 1_000_000 + n - 1},
        "summary": {"n_episodes": n, "successes": successes, "success_rate": sr.rate, "ci95_low": sr.low,
                    "ci95_high": sr.high, "summary": f"success {sr}"},
        "created": "2025-01-01T00:00:00",
    }  # fmt: skip


def _rows(text: str) -> list[str]:
    section = text[text.index(mc.EVAL_BEGIN) : text.index(mc.EVAL_END)]
    return [line for line in section.splitlines() if line.startswith("| `")]


@pytest.mark.slow
def test_a_saved_checkpoint_carries_a_card_naming_paper_task_dataset_config(checkpoint, door_root):
    text = (checkpoint / "README.md").read_text()
    meta = LeRobotDatasetMetadata("local/door", root=door_root)
    assert "Seq2Seq Imitation Learning for Tactile Feedback-based Manipulation" in text
    assert "Yang et al., ICRA 2023" in text and "@inproceedings{yang2023seq2seq" in text
    assert text.count("# Seq2Seq: open the door") == 1  # the dataset's task string
    assert "**Simulated task:** `door_open`" in text and "randomization `off`" in text
    assert "**Repository id:** `local/door`" in text and f"`{door_root}`" in text
    assert f"**Episodes:** {meta.total_episodes}" in text and f"**Frames:** {meta.total_frames}" in text
    assert "| policy type | `seq2seq` |" in text and "| dim_model | `32` |" in text
    assert "| exploration_bank_size | `2` |" in text  # the (compacted) bank the checkpoint holds
    assert "Not evaluated yet" in text and "Not recorded in this card" in text  # no train_config.json yet
    card = ModelCard.load(checkpoint / "README.md")
    assert card.data.library_name == "lerobot" and card.data.datasets == ["local/door"]
    assert set(mc.TAGS) <= set(card.data.tags)
    facts = mc.card_facts(card)
    assert facts is not None and facts.dataset is not None
    assert (facts.policy_type, facts.dataset.episodes, facts.dataset.sim_task) == ("seq2seq", 2, "door_open")
    assert facts.inputs == {"observation.state": [18]} and facts.outputs == {"action": [6]}


def test_the_card_round_trips_through_huggingface_hub(checkpoint, tmp_path):
    card = ModelCard.load(checkpoint / "README.md")
    assert str(card) == (checkpoint / "README.md").read_text()
    mc.save_card(card, tmp_path)
    again = ModelCard.load(tmp_path / "README.md")
    assert again.data.to_dict() == card.data.to_dict() and again.text == card.text
    assert mc.card_facts(again) == mc.card_facts(card)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]  # no temporary file left


@pytest.mark.parametrize("kind", ["bc_lstm", "act_state", "diffusion_state"])
def test_the_baselines_carry_a_card_too(kind, synthetic_root, tmp_path):
    if kind == "bc_lstm":
        cfg: PreTrainedConfig = BCLSTMConfig(device="cpu", history=4, dim_model=16, n_layers=1)
    else:
        variant = kind.removesuffix("_state")
        section = json.loads((REPO / "configs" / f"door_open_{variant}.json").read_text())["policy"]
        cfg = draccus.decode(PreTrainedConfig, section)
    policy, _, _ = build(cfg, synthetic_root)
    policy.save_pretrained(tmp_path)
    text = (tmp_path / "README.md").read_text()
    title = {"bc_lstm": "BC-LSTM", "act_state": "ACT", "diffusion_state": "Diffusion Policy"}[kind]
    assert text.count(f"# {title}") == 1 and f"| policy type | `{kind}` |" in text
    assert "Yang et al., ICRA 2023" in text and "**Repository id:** `local/synthetic`" in text
    assert '**Task:** "synthetic"' in text


def test_a_loaded_checkpoint_keeps_its_card_facts(checkpoint, door_root, tmp_path):
    loaded = Seq2SeqPolicy.from_pretrained(checkpoint)
    loaded.save_pretrained(tmp_path / "resaved")
    before, after = (mc.card_facts(mc.load_card(p)) for p in (checkpoint, tmp_path / "resaved"))
    assert after is not None and before is not None
    assert after.dataset == before.dataset and after.dataset is not None and after.initialized_from is None
    # created from a dataset on top of a checkpoint (fine-tuning, a resumed run): that dataset, and the origin
    cfg = PreTrainedConfig.from_pretrained(str(checkpoint))
    cfg.pretrained_path = checkpoint
    tuned = make_policy(cfg, ds_meta=LeRobotDatasetMetadata("local/tuned", root=door_root))
    tuned.save_pretrained(tmp_path / "tuned")
    facts = mc.card_facts(mc.load_card(tmp_path / "tuned"))
    assert facts is not None and facts.dataset is not None
    assert facts.dataset.repo_id == "local/tuned" and facts.initialized_from == str(checkpoint)


@pytest.mark.slow
def test_an_evaluation_adds_its_success_line_and_a_re_evaluation_replaces_it(checkpoint, door_root, tmp_path):
    ckpt = _copy(checkpoint, tmp_path)
    (ckpt / "train_config.json").write_text(
        json.dumps({**TRAIN_CONFIG, "dataset": {**TRAIN_CONFIG["dataset"], "root": str(door_root)}})
    )
    out = evaluation.evaluate(
        evaluation.EvalConfig(policy_path=str(ckpt), episodes=2, seed=0, n_envs=2, progress=False)
    )
    assert out["model_card"] == str(ckpt / "README.md")
    text = (ckpt / "README.md").read_text()
    [row] = _rows(text)
    assert out["summary"]["summary"].removeprefix("success ") in row
    assert row.startswith("| `door_open` | 2 | 1000000-1000001 |") and "| off | as sensed |" in row
    assert "Not evaluated yet" not in text
    assert "| steps | 1500 |" in text and "| batch size | 32 |" in text and "| seed | 1000 |" in text
    # the same settings again: replaced, not added
    mc.record_evaluation(ckpt, mc.Evaluation.from_eval_output({**_eval_out(1, n=2), "created": "later"}))
    [row] = _rows((ckpt / "README.md").read_text())
    assert "1/2 = 50.0% [95% CI 9.5, 90.5]" in row and row.endswith("| later |")
    # new settings: added
    mc.record_evaluation(ckpt, mc.Evaluation.from_eval_output(_eval_out(7, randomize="bias")))
    mc.record_evaluation(ckpt, mc.Evaluation.from_eval_output(_eval_out(3, zero_wrench=True)))
    rows = _rows((ckpt / "README.md").read_text())
    assert len(rows) == 3
    assert "| bias | as sensed |" in rows[1] and "7/10 = 70.0%" in rows[1]
    assert "zeroed (touch ablation)" in rows[2] and "3/10 = 30.0%" in rows[2]
    card = ModelCard.load(ckpt / "README.md")
    assert [e["successes"] for e in card.data.to_dict()[mc.EVALUATIONS_KEY]] == [1, 7, 3]


def test_no_card_leaves_the_card_alone(checkpoint, tmp_path):
    ckpt = _copy(checkpoint, tmp_path)
    before = (ckpt / "README.md").read_text()
    rc = ev.main(["--policy.path", str(ckpt), "--episodes", "1", "--n-envs", "1", "--no-seed-check",
                  "--no-card", "--no-progress", "--output-dir", str(tmp_path / "out")])  # fmt: skip
    assert rc == 0 and (tmp_path / "out" / "eval_info.json").is_file()
    assert (ckpt / "README.md").read_text() == before


def test_a_card_that_is_not_ours_keeps_its_text(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"type": "act"}))
    (tmp_path / "README.md").write_text("---\nlicense: mit\n---\n\n# My policy\n\nHand-written notes.\n")
    mc.record_evaluation(tmp_path, mc.Evaluation.from_eval_output(_eval_out(4)))
    mc.record_evaluation(tmp_path, mc.Evaluation.from_eval_output(_eval_out(5)))
    card = ModelCard.load(tmp_path / "README.md")
    assert card.data.license == "mit" and card.text.startswith("\n# My policy\n\nHand-written notes.\n")
    [row] = _rows(card.text)
    assert "5/10 = 50.0%" in row and mc.card_facts(card) is None
    # a checkpoint folder without a card gets ours, from its config.json and train_config.json
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "config.json").write_text(json.dumps({"type": "bc_lstm", "input_features": {}}))
    (bare / "train_config.json").write_text(json.dumps(TRAIN_CONFIG))
    mc.record_evaluation(bare, mc.Evaluation.from_eval_output(_eval_out(6)))
    text = (bare / "README.md").read_text()
    assert "# BC-LSTM" in text and "**Repository id:** `local/door`" in text and "| steps | 1500 |" in text
    assert len(_rows(text)) == 1


def test_a_card_that_cannot_be_written_is_a_warning(tmp_path, caplog):
    with caplog.at_level(logging.WARNING):
        assert evaluation.record_in_card(tmp_path / "missing", _eval_out(1)) is None
    assert "the result was not recorded in the model card of" in caplog.text


@pytest.mark.skipif(not is_offline_mode(), reason="online, generate_model_card validates with the Hub")
def test_generate_model_card_is_ours_and_needs_no_network(checkpoint, door_root):
    """LeRobot's hook (push_model_to_hub): our card, with the run's training settings."""
    policy = Seq2SeqPolicy.from_pretrained(checkpoint)
    cfg = SimpleNamespace(
        steps=200, batch_size=8, seed=3, optimizer=SimpleNamespace(type="adamw", lr=1e-3),
        dataset=SimpleNamespace(episodes=[0, 1], eval_split=0.0),
    )  # fmt: skip
    meta = LeRobotDatasetMetadata("local/door", root=door_root)
    card = policy.generate_model_card("local/door", "seq2seq", None, ["extra"], cfg=cfg, dataset_meta=meta)
    text = str(card)
    assert (
        "Yang et al., ICRA 2023" in text
        and "| steps | 200 |" in text
        and "| dataset episodes | [0, 1] |" in text
    )
    assert {"extra", "seq2seq", "tactile"} <= set(card.data.tags)


def test_zero_wrench_feeds_zeros_in_the_wrench_and_the_rest_unchanged():
    class Recorder:
        name = "recorder"

        def __init__(self) -> None:
            self.seen: list[np.ndarray] = []

        def reset(self, seeds, obs, infos) -> None:
            self.seen.append(np.copy(obs))

        def act(self, obs, infos) -> np.ndarray:
            self.seen.append(np.copy(obs))
            return np.zeros((obs.shape[0], 6), np.float32)

    rng = np.random.default_rng(0)
    obs = rng.normal(size=(3, 18)).astype(np.float32)
    original = obs.copy()
    inner = Recorder()
    policy = rollout.ZeroWrench(inner)
    policy.reset([0, 1, 2], obs, [{}] * 3)
    policy.act(obs, [{}] * 3)
    for seen in inner.seen:
        assert np.all(seen[:, :6] == 0.0)
        np.testing.assert_array_equal(seen[:, 6:], original[:, 6:])
    np.testing.assert_array_equal(obs, original)  # the caller's observations are not modified
    assert policy.name == "recorder (wrench zeroed)"
    # through the harness: every observation the policy gets has a zero wrench, and the config says so
    inner = Recorder()
    cfg = evaluation.EvalConfig(policy_path="stub", episodes=1, seed=0, n_envs=1, progress=False,
                                zero_wrench=True, seed_check=False)  # fmt: skip
    out = evaluation.evaluate(cfg, policy=inner)
    assert len(inner.seen) > 1 and all(np.all(s[:, :6] == 0.0) for s in inner.seen)
    assert any(np.abs(s[:, 6:]).max() > 0 for s in inner.seen)  # the pose still reaches the policy
    assert out["config"]["zero_wrench"] is True and out["config"]["policy"] == "recorder (wrench zeroed)"

"""seq2seq-dagger: the loop's episodes, phases and sources, the consecutive-success rule, resuming after a
kill, the expert's correction continuing bit-exactly from the state before the skill, a person's
teleoperator as the expert, and one real run through lerobot-train and the Seq2Seq checkpoint.

The loop tests inject a scripted learner (the task's exploration, then the oracle skill when its schedule
says "succeed" or a few still steps when it says "fail") and a trainer that writes nothing, so the stop
rule and the resume are tested deterministically on the real env and the real dataset writer.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import sim_envs
from dataset_tools import schema
from dataset_tools.reader import read_episodes
from dataset_tools.validate import validate
from lerobot_seq2seq.harness import dagger as dg
from lerobot_seq2seq.harness.rollout import recorded_seeds
from lerobot_seq2seq.scripts import dagger as cli
from lerobot_seq2seq.teleop_expert import TeleopExpert
from sim_envs.experts import run_expert_episode
from sim_envs.experts.base import Expert

DOOR = sim_envs.get_task("door_open")
FAIL_HOLD = 5  # still steps of a failing scripted skill
# Which checkpoints succeed, by the number of demos they were trained on: 2 -> fail, 3 and 4 -> succeed.
SCHEDULE = {2: False, 3: True, 4: True}


class KilledError(Exception):
    """Stands for the process being killed at that point."""


class Hold:
    """A skill that holds still for `n` steps (the door stays shut: a failed skill)."""

    def __init__(self, n: int) -> None:
        self.n, self.t = n, n

    def reset(self, obs: np.ndarray, info: dict[str, Any], rng: np.random.Generator) -> None:
        self.t = 0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        self.t += 1
        return np.zeros(6, np.float32)

    @property
    def done(self) -> bool:
        return self.t >= self.n


class ScriptedLearner:
    """The task's exploration expert, then the oracle skill (`succeed`) or `Hold` (fail)."""

    def __init__(self, succeed: bool, kill: bool = False) -> None:
        self.succeed, self.kill = succeed, kill

    def reset(self) -> None:
        self.experts = [DOOR.make_exploration(), DOOR.make_skill() if self.succeed else Hold(FAIL_HOLD)]
        self.phase = -1

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> dg.LearnerStep:
        if self.kill:
            raise KilledError("killed during the policy's rollout")
        if self.phase < 0 or (self.phase == 0 and self.experts[0].done):
            self.phase += 1
            self.experts[self.phase].reset(obs, info, np.random.default_rng(0))
        expert = self.experts[self.phase]
        action = expert.act(obs, info)
        return dg.LearnerStep(action, float(self.phase), self.phase == 1 and expert.done)


def trained_on(checkpoint: Path) -> int:
    return int(re.search(r"demos_(\d+)", str(checkpoint)).group(1))


class FakeTrainer:
    """Records its calls and returns a checkpoint folder per call; raises KilledError at call `kill_at`."""

    def __init__(self, kill_at: int | None = None) -> None:
        self.calls: list[tuple[str, int, str | None]] = []
        self.kill_at = kill_at

    def __call__(self, output_dir: Path, steps: int, init: Path | None, seed: int) -> Path:
        self.calls.append((output_dir.name, steps, None if init is None else Path(init).parts[-4]))
        if self.kill_at == len(self.calls):
            raise KilledError("killed during a fine-tune")
        ckpt = output_dir / "checkpoints" / "last" / "pretrained_model"
        ckpt.mkdir(parents=True)
        return ckpt


def config(tmp: Path, **kw: Any) -> dg.DaggerConfig:
    base = dict(
        env="door_open", root=tmp / "data", output_dir=tmp / "out", initial_explorations=2, max_demos=10,
        stop_after=2, seed=0, initial_steps=7, finetune_steps=3, final_steps=0, progress=False,
    )  # fmt: skip
    base.update(kw)
    return dg.DaggerConfig(**base)


def learners(kill_at_demos: int | None = None):
    return lambda ckpt: ScriptedLearner(SCHEDULE[trained_on(ckpt)], kill=trained_on(ckpt) == kill_at_demos)


@pytest.fixture(scope="module")
def reference(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[dg.DaggerConfig, dg.DaggerState, FakeTrainer]:
    """An uninterrupted run: 2 initial demos; iteration 1 fails (expert corrects), 2 and 3 succeed: stop."""
    cfg = config(tmp_path_factory.mktemp("dagger_ref"))
    trainer = FakeTrainer()
    state = dg.run_dagger(cfg, trainer=trainer, make_learner=learners())
    return cfg, state, trainer


def sidecar(root: Path) -> list[dict[str, Any]]:
    return schema.read_episode_sidecar(root)


@pytest.mark.slow
def test_loop_adds_the_pairs_with_their_sources_and_stops_after_consecutive_successes(reference):
    cfg, state, trainer = reference
    assert state.demos == 5 and state.iteration == 3 and state.policy_successes == 2
    assert state.stop_reason == "2 consecutive policy successes"
    rows = sidecar(cfg.root)
    assert [r["skill_source"] for r in rows] == ["expert", "expert", "expert", "policy", "policy"]
    assert [r["exploration_source"] for r in rows] == ["expert", "expert", "policy", "policy", "policy"]
    assert [r["dagger_iteration"] for r in rows] == [0, 0, 1, 2, 3]
    assert [r.get("policy_success") for r in rows] == [None, None, False, True, True]
    assert [r["seed"] for r in rows] == [0, 1, 2, 3, 4]
    episodes = read_episodes(cfg.root)
    for ep in episodes:
        p = ep.phases
        assert p[0] == schema.PHASE_EXPLORATION and p[-1] == schema.PHASE_SKILL and np.all(np.diff(p) >= 0)
        assert ep.n_exploration == 30 and ep.n_skill > 20, (ep.n_exploration, ep.n_skill)
    report = validate(cfg.root)
    assert report.ok, report.problems
    # trained first on the 2 initial demos, fine-tuned after iterations 1 and 2; the streak stops it
    # without a fine-tune on the 5th demo
    assert trainer.calls == [
        ("demos_002", cfg.initial_steps, None), ("demos_003", cfg.finetune_steps, "demos_002"),
        ("demos_004", cfg.finetune_steps, "demos_003"),
    ]  # fmt: skip
    assert state.checkpoint is not None and trained_on(Path(state.checkpoint)) == 4
    # every env step is counted: the stored frames plus the failed skill that the expert replaced
    assert state.interaction_steps == sum(len(ep) for ep in episodes) + FAIL_HOLD
    with open(cfg.output_dir / dg.LOG_FILE) as fh:
        log = list(csv.DictReader(fh))
    assert [r["source"] for r in log] == ["expert", "policy", "policy"]
    assert [int(r["success"]) for r in log] == [0, 1, 1]
    assert [float(r["rolling_success"]) for r in log] == [0.0, 0.5, round(2 / 3, 4)]
    assert [int(r["trained_on"]) for r in log] == [2, 3, 4]
    assert int(log[-1]["interaction_steps"]) == state.interaction_steps
    saved = json.loads((cfg.output_dir / dg.STATE_FILE).read_text())
    assert saved["consecutive_successes"] == 2 and saved["next_seed"] == 5
    assert recorded_seeds(cfg.root) >= {0, 1, 2, 3, 4}  # seq2seq-eval refuses these seeds


def test_the_correction_continues_from_the_state_before_the_skill_bit_exactly(reference):
    """Episode 2: the policy explored, held still for 5 steps (failed), the env was put back and the oracle
    skill ran. Replaying its exploration on a fresh env and running the oracle skill from there, with no
    failed attempt in between, gives the very same frames."""
    cfg, _, _ = reference
    ep = read_episodes(cfg.root, [2])[0]
    n = ep.n_exploration
    env = DOOR.make_env().unwrapped
    obs, info = env.reset(seed=2)
    for a in ep.actions[:n]:
        obs, _, _, _, info = env.step(a)
    skill = DOOR.make_skill()
    skill.reset(obs, info, np.random.default_rng([2, 8]))
    states = []
    while not skill.done:
        states.append(obs)
        obs, _, terminated, _, info = env.step(skill.act(obs, info))
        if terminated:
            break
    env.close()
    assert bool(info["is_success"])
    np.testing.assert_array_equal(np.stack(states), ep.states[n:])


@pytest.mark.parametrize("kill", ["during the fine-tune after iteration 2", "during iteration 2's rollout"])
@pytest.mark.slow
def test_resume_after_a_kill_gives_the_uninterrupted_run(tmp_path, reference, kill):
    ref_cfg, ref_state, _ = reference
    cfg = config(tmp_path)
    if kill.startswith("during the fine-tune"):
        trainer, make_learner = FakeTrainer(kill_at=3), learners()
    else:
        trainer, make_learner = FakeTrainer(), learners(kill_at_demos=3)
    with pytest.raises(KilledError):
        dg.run_dagger(cfg, trainer=trainer, make_learner=make_learner)
    assert validate(cfg.root).ok  # a loadable, valid dataset at the kill
    kept = len(sidecar(cfg.root))
    assert kept == (4 if kill.startswith("during the fine-tune") else 3)

    with pytest.raises(dg.DaggerError, match=re.escape("pass --resume to continue that run")):
        dg.run_dagger(cfg, trainer=FakeTrainer(), make_learner=learners())
    again = FakeTrainer()
    state = dg.run_dagger(config(tmp_path, resume=True), trainer=again, make_learner=learners())
    # only the interrupted work is redone: the fine-tune on 4 demos, or iteration 2 and then that fine-tune
    assert again.calls == [("demos_004", cfg.finetune_steps, "demos_003")]
    skip = {"checkpoint"}
    assert {k: v for k, v in asdict(state).items() if k not in skip} == {
        k: v for k, v in asdict(ref_state).items() if k not in skip
    }
    assert sidecar(cfg.root) == sidecar(ref_cfg.root)
    got, want = read_episodes(cfg.root), read_episodes(ref_cfg.root)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)
    assert (cfg.output_dir / dg.LOG_FILE).read_text() == (ref_cfg.output_dir / dg.LOG_FILE).read_text()
    # a finished run resumed again stops at once
    final = dg.run_dagger(config(tmp_path, resume=True), trainer=FakeTrainer(), make_learner=learners())
    assert final.demos == 5 and final.iteration == 3


@pytest.mark.slow
def test_max_demos_stops_after_a_last_fine_tune(tmp_path):
    trainer = FakeTrainer()
    state = dg.run_dagger(
        config(tmp_path, max_demos=4, stop_after=5), trainer=trainer, make_learner=learners()
    )
    assert state.demos == 4 and state.iteration == 2
    assert state.stop_reason == "4 demos (--max-demos 4)"
    assert [c[0] for c in trainer.calls] == ["demos_002", "demos_003", "demos_004"]  # the last one on all 4


def test_settings_and_targets_are_checked(tmp_path, reference, capsys):
    ref_cfg, _, _ = reference
    with pytest.raises(
        dg.DaggerError, match=re.escape("--max-demos 5, expected more than --initial-explorations 5")
    ):
        dg.DaggerConfig(env="door_open", root=tmp_path / "d", output_dir=tmp_path / "o", max_demos=5)
    with pytest.raises(dg.DaggerError, match=re.escape("expected --key=value (e.g. --policy.dim_model=64)")):
        dg.DaggerConfig(env="door_open", root=tmp_path / "d", output_dir=tmp_path / "o", train_args=("x",))
    args = ["--root", str(ref_cfg.root), "--output-dir", str(ref_cfg.output_dir), "--no-progress"]
    assert cli.main(args) == cli.EXIT_ERROR
    assert (
        "already exist: pass --resume to continue that run, --overwrite to start over"
        in capsys.readouterr().err
    )
    assert len(sidecar(ref_cfg.root)) == 5  # untouched
    assert cli.main(["--root", str(tmp_path / "d"), "--output-dir", str(tmp_path / "o"), "--resume"]) == 1
    assert "nothing to resume: no " in capsys.readouterr().err
    assert cli.main([*args, "--resume", "--seed", "3"]) == 1
    assert "--resume with seed=3, but the run in" in capsys.readouterr().err
    mine = tmp_path / "out" / "notes.txt"  # --overwrite removes the dataset and the run's own files only
    mine.parent.mkdir()
    mine.write_text("keep")
    (tmp_path / "out" / dg.LOG_FILE).write_text("old")
    (tmp_path / "data").mkdir()
    cfg = config(tmp_path, overwrite=True, max_demos=3, initial_explorations=2)
    dg.Dagger(cfg, trainer=FakeTrainer(), make_learner=learners())
    assert mine.read_text() == "keep" and not (tmp_path / "out" / dg.LOG_FILE).exists()
    assert not (tmp_path / "data").exists()
    assert (
        cli.main(["--env", "nope", "--root", str(tmp_path / "d"), "--output-dir", str(tmp_path / "o")]) == 1
    )
    assert "--env 'nope' is not a task; expected one of door_open, snap_on" in capsys.readouterr().err


# ── a person as the expert: LeRobot's Teleoperator interface, scripted ──────────────────────────────────


def scripted_teleop(tmp_path: Path, deltas: list[dict[str, float]], end_at: int):
    """A LeRobot Teleoperator that plays `deltas` and signals success (the person's "done") at `end_at`."""
    from lerobot.teleoperators import Teleoperator, TeleopEvents
    from lerobot.teleoperators.keyboard import KeyboardTeleopConfig

    class Scripted(Teleoperator):
        config_class = KeyboardTeleopConfig
        name = "scripted"

        def __init__(self) -> None:
            super().__init__(KeyboardTeleopConfig(calibration_dir=tmp_path / "calib"))
            self.t, self.connected = 0, False

        action_features = property(lambda self: {"delta_x": float, "delta_y": float, "delta_z": float})
        feedback_features = property(lambda self: {})
        is_connected = property(lambda self: self.connected)
        is_calibrated = property(lambda self: True)

        def connect(self, calibrate: bool = True) -> None:
            self.connected = True

        def calibrate(self) -> None: ...

        def configure(self) -> None: ...

        def get_action(self) -> dict[str, float]:
            a = deltas[min(self.t, len(deltas) - 1)]
            self.t += 1
            return a

        def get_teleop_events(self) -> dict[Any, bool]:
            return {TeleopEvents.SUCCESS: self.t >= end_at, TeleopEvents.TERMINATE_EPISODE: False}

        def send_feedback(self, feedback: dict[str, Any]) -> None: ...

        def disconnect(self) -> None:
            self.connected = False

    return Scripted()


def test_a_teleoperated_person_is_an_expert(tmp_path):
    explore = scripted_teleop(tmp_path, [{"delta_x": 1.0, "delta_y": 0.0, "delta_z": -1.0}], end_at=4)
    skill = scripted_teleop(tmp_path, [{"delta_x": 0.0, "delta_y": 0.5, "delta_z": 0.0}], end_at=3)
    person = TeleopExpert(explore)
    env = DOOR.make_env()
    with pytest.raises(RuntimeError, match=re.escape("is not connected: call its connect() first")):
        person.reset(np.zeros(18), {}, np.random.default_rng(0))
    explore.connect()
    skill.connect()
    rec = run_expert_episode(
        env, 5, exploration=person, skill=TeleopExpert(skill, step=(0.01,) * 3 + (0.05,) * 3)
    )
    env.close()
    np.testing.assert_array_equal(rec.phases, [0, 0, 0, 0, 1, 1, 1])  # the person ends each phase
    np.testing.assert_allclose(rec.actions[:4], [[0.01, 0, -0.01, 0, 0, 0]] * 4, atol=1e-7)
    np.testing.assert_allclose(rec.actions[4:], [[0, 0.005, 0, 0, 0, 0]] * 3, atol=1e-7)
    with pytest.raises(ValueError, match=re.escape("step has 3 values, expected 6")):
        TeleopExpert(explore, step=(0.01, 0.01, 0.01))
    plugin = dg.ExpertPlugin("person", lambda: TeleopExpert(explore), lambda: TeleopExpert(skill))
    assert isinstance(plugin.make_skill(), Expert)


# ── the real thing, tiny: lerobot-train, the Seq2Seq checkpoint, the oracle correcting it ─────────────────


@pytest.mark.parametrize("stop", ["streak", "max demos"])
@pytest.mark.slow
def test_the_result_is_a_policy_trained_from_scratch_on_every_demo(tmp_path, stop):
    kw = {"final_steps": 11} if stop == "streak" else {"final_steps": 11, "max_demos": 4, "stop_after": 5}
    trainer = FakeTrainer()
    state = dg.run_dagger(config(tmp_path, **kw), trainer=trainer, make_learner=learners())
    fine_tunes = ["demos_002", "demos_003", "demos_004"]
    assert [c[0] for c in trainer.calls] == [*fine_tunes, "final"]
    assert trainer.calls[-1] == ("final", 11, None)  # from scratch, on the whole dataset
    assert state.final and Path(state.checkpoint).parts[-4] == "final"
    assert trained_on(Path(state.collection_checkpoint)) == 4  # the last policy that collected
    saved = json.loads((tmp_path / "out" / dg.STATE_FILE).read_text())
    assert saved["checkpoint"] == state.checkpoint and saved["final"] is True


@pytest.mark.slow
def test_resume_after_a_kill_during_the_final_training_redoes_only_it(tmp_path):
    with pytest.raises(KilledError):
        dg.run_dagger(
            config(tmp_path, final_steps=11), trainer=FakeTrainer(kill_at=4), make_learner=learners()
        )
    again = FakeTrainer()
    state = dg.run_dagger(
        config(tmp_path, final_steps=11, resume=True), trainer=again, make_learner=learners()
    )
    assert again.calls == [("final", 11, None)] and state.final and state.demos == 5
    done = FakeTrainer()
    dg.run_dagger(config(tmp_path, final_steps=11, resume=True), trainer=done, make_learner=learners())
    assert done.calls == []  # a finished run resumed again trains nothing


@pytest.mark.slow
def test_a_tiny_real_run_through_lerobot_train(tmp_path, capsys):
    root, out = tmp_path / "data", tmp_path / "out"
    args = [
        "--env", "door_open", "--root", str(root), "--output-dir", str(out), "--initial-explorations", "2",
        "--max-demos", "3", "--initial-steps", "4", "--finetune-steps", "2", "--batch-size", "4",
        "--policy.dim_model=32", "--policy.dim_feedforward=64", "--num_workers=0",
    ]  # fmt: skip
    assert cli.main(args) == cli.EXIT_OK
    printed = capsys.readouterr().out
    assert "[dagger door_open] iteration 1 (seed 2): policy " in printed and "interaction steps" in printed
    rows = sidecar(root)
    assert len(rows) == 3 and rows[2]["exploration_source"] == "policy"
    assert rows[2]["skill_source"] in ("policy", "expert")
    episodes = read_episodes(root)
    # the policy's exploration is one of its bank's, i.e. one of the initial expert explorations
    n = episodes[2].n_exploration
    assert any(
        ep.n_exploration == n and np.allclose(ep.actions[:n], episodes[2].actions[:n], atol=1e-6)
        for ep in episodes[:2]
    )
    assert validate(root).ok
    state = json.loads((out / dg.STATE_FILE).read_text())
    assert state["trained_demos"] == 3 and state["iteration"] == 1
    # the result: trained from scratch on the 3 demos for --initial-steps (the default --final-steps)
    final = Path(state["checkpoint"])
    assert state["final"] and final.parts[-4] == "final" and (final / "model.safetensors").is_file()
    final_cfg = json.loads((final / "train_config.json").read_text())
    assert final_cfg["policy"]["pretrained_path"] is None and final_cfg["steps"] == 4
    ckpt = Path(state["collection_checkpoint"])
    assert (ckpt / "model.safetensors").is_file()
    train_cfg = json.loads((ckpt / "train_config.json").read_text())
    assert Path(train_cfg["dataset"]["root"]) == root.absolute()
    first = out / "train" / "demos_002" / "checkpoints" / "last" / "pretrained_model"
    assert Path(train_cfg["policy"]["pretrained_path"]) == first  # fine-tuned from the first policy
    assert train_cfg["policy"]["dim_model"] == 32
    # the fine-tuned policy keeps its first checkpoint's exploration bank (the initial expert explorations)
    from safetensors.torch import load_file

    bank, first_bank = load_file(ckpt / "model.safetensors"), load_file(first / "model.safetensors")
    assert torch.equal(bank["bank_actions"], first_bank["bank_actions"])
    assert len(bank["bank_lengths"]) <= 2 and bool((bank["bank_lengths"] == 30).all())

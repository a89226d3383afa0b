"""seq2seq-eval: success counting, outputs, held-out seeds, and agreement with lerobot-eval.

The lerobot-eval agreement uses two checkpoints: a test-only open-loop replay policy (registered below as
the LeRobot policy type `eval_test_replay`) that replays the expert's actions for some seeds and holds
still for others, so both harnesses must pair the same seed with the same env to agree on a mixed success
list; and a small Seq2Seq checkpoint built from recorded expert demos, run through the real `lerobot-eval`.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.optimizers import AdamConfig
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor

import lerobot_policy_seq2seq  # noqa: F401  registers policies and envs
from dataset_tools import schema
from lerobot_seq2seq.harness import checkpoints, evaluation, rollout, tasks
from lerobot_seq2seq.scripts import eval as ev
from lerobot_seq2seq.scripts.stats import SuccessRate
from sim_envs.tasks.registry import get_task
from tests.scripts.conftest import save_processors

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
ENV["PYTHONPATH"] = os.pathsep.join([str(REPO), ENV.get("PYTHONPATH", "")])
PLAN_STEPS = 100


# ── a test-only LeRobot policy: open-loop replay of one action sequence per episode index ────────────────


@PreTrainedConfig.register_subclass("eval_test_replay")
@dataclass
class EvalReplayConfig(PreTrainedConfig):
    """Episode j (the j-th env over the waves, wave = number of reset() calls) replays plans[j]; with
    hold_above_force > 0, an episode whose first observed force |f| (N) exceeds it holds still instead (the
    observation decides: a sensor randomization changes outcomes)."""

    n_plans: int = 1
    wave_size: int = 1
    hold_above_force: float = 0.0
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=dict)

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return [0]

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=1e-3)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        pass


class EvalReplayPolicy(PreTrainedPolicy):
    config_class = EvalReplayConfig
    name = "eval_test_replay"
    plans: Tensor

    def __init__(self, config: EvalReplayConfig, **kwargs: Any) -> None:
        super().__init__(config)
        self.config: EvalReplayConfig = config
        self.register_buffer("plans", torch.zeros(config.n_plans, PLAN_STEPS, schema.ACTION_DIM))
        self.dummy = torch.nn.Parameter(torch.zeros(1))
        self.wave, self.t = -1, 0
        self.hold = torch.zeros(config.wave_size, dtype=torch.bool)

    def get_optim_params(self) -> Any:
        return self.parameters()

    def reset(self) -> None:
        self.wave, self.t = self.wave + 1, 0

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        return self.dummy.sum(), {}

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        return self.select_action(batch).unsqueeze(1)  # (B, 1, A)

    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        B = batch[schema.OBS_STATE].shape[0]
        assert self.config.wave_size == B, (B, self.config.wave_size)
        j = torch.arange(B) + self.wave * B  # (B,) episode indices of this wave
        t = min(self.t, PLAN_STEPS - 1)
        if self.t == 0 and self.config.hold_above_force > 0:
            force = batch[schema.OBS_STATE][:, :3].norm(dim=1)  # (B,) N, the first observation's
            self.hold = force > self.config.hold_above_force
        self.t += 1
        actions = self.plans[j.clamp(max=self.config.n_plans - 1), t]  # (B, A)
        return actions * (~self.hold).unsqueeze(1)  # (B, A)


# ── fixtures ─────────────────────────────────────────────────────────────────────────────────────────────


EVAL_SEED = 3  # --seed of the agreement tests: episodes use EVAL_SEED_BASE + 3 + j
N_AGREE, WAVE = 4, 2
FRAME = (24, 32)  # (H, W) of the stubbed frames lerobot-eval writes its videos from


def _expert_records(task: str) -> list[Any]:
    from sim_envs.experts import run_expert_episode

    env = get_task(task).make_env()
    try:
        return [run_expert_episode(env, s) for s in rollout.eval_seeds(EVAL_SEED, N_AGREE)]
    finally:
        env.close()


def _replay_checkpoint(records: list[Any], out: Path) -> tuple[Path, list]:
    """A checkpoint that replays the expert's actions for episodes 0, 1, 3 and holds still in episode 2."""
    cfg = EvalReplayConfig(n_plans=N_AGREE, wave_size=WAVE, device="cpu")
    cfg.input_features = {schema.OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(18,))}
    cfg.output_features = {schema.ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(6,))}
    policy = EvalReplayPolicy(cfg)
    expected = []
    for j, rec in enumerate(records):
        if j == 2:
            expected.append(False)
            continue
        policy.plans[j, : len(rec.actions)] = torch.from_numpy(rec.actions)
        expected.append(bool(rec.success))
    out = out / "pretrained_model"
    policy.save_pretrained(out)
    save_processors(cfg, out)
    return out, expected


@pytest.fixture(scope="module")
def expert_records() -> list[Any]:
    return _expert_records("door_open")


@pytest.fixture(scope="module")
def replay_ckpt(tmp_path_factory: pytest.TempPathFactory, expert_records: list[Any]) -> tuple[Path, list]:
    """The door's expert actions for episodes 0, 1, 3; nothing (hold still) for episode 2."""
    return _replay_checkpoint(expert_records, tmp_path_factory.mktemp("replay"))


def _lerobot_eval(
    cmd: list[str],
    ckpt: Path,
    out: Path,
    extra: tuple[str, ...] = (),
    async_envs: bool = False,
    task: str = "door_open",
) -> list[bool]:
    args = [
        f"--policy.path={ckpt}",
        f"--env.type={task}",
        f"--eval.n_episodes={N_AGREE}",
        f"--eval.batch_size={WAVE}",
        "--policy.device=cpu",
        f"--seed={schema.EVAL_SEED_BASE + EVAL_SEED}",
        f"--output_dir={out}",
        # lerobot-eval's default is async envs (worker processes, which import the gym id's namespace)
        f"--eval.use_async_envs={str(async_envs).lower()}",
        # the frames of lerobot-eval's videos: the stub's size (see _launcher)
        f"--env.render_width={FRAME[1]}",
        f"--env.render_height={FRAME[0]}",
        *extra,
    ]
    r = subprocess.run(cmd + args, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    [task] = info["per_task"]
    return [bool(s) for s in task["metrics"]["successes"]]


def _launcher(import_test_policy: bool) -> list[str]:
    """`lerobot-eval` (its own entry point, `lerobot.scripts.lerobot_eval:main`, plugin discovery included)
    with the env's render() stubbed: lerobot-eval always writes videos of up to 10 episodes, and MuJoCo's
    software EGL renderer takes ~0.17 s a frame here, 90% of the run. Frames only feed the videos."""
    lines = [
        "import numpy as np",
        "import sim_envs.base_env as b",
        f"b.ImpedanceEnv.render = lambda self: np.full({(*FRAME, 3)}, 128, np.uint8)",
        *(["import tests.scripts.test_eval"] if import_test_policy else []),
        "from lerobot.scripts.lerobot_eval import main",
        "main()",
    ]
    return [sys.executable, "-c", "; ".join(lines)]


def _ours(ckpt: Path, tmp: Path, task: str = "door_open") -> dict[str, Any]:
    cfg = evaluation.EvalConfig(
        policy_path=str(ckpt), env=task, episodes=N_AGREE, seed=EVAL_SEED, n_envs=WAVE, output_dir=str(tmp),
        progress=False,
    )  # fmt: skip
    return evaluation.evaluate(cfg)


# ── success counting on scripted policies made from the expert ──────────────────────────────────────────


class MaskedExpert(rollout.ExpertPolicy):
    """The expert in envs whose seed is even; zero actions (the door stays shut) in the others."""

    def act(self, obs: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        a = super().act(obs, infos)
        a[[s.seed % 2 == 1 for s in self.slots]] = 0.0
        return a


def test_expert_policy_matches_run_expert_episode(expert_records: list[Any]) -> None:
    vec = rollout.make_vector_env("door_open", WAVE)
    try:
        res = rollout.run_episodes(
            rollout.ExpertPolicy(), vec, rollout.eval_seeds(EVAL_SEED, N_AGREE), progress=False
        )
    finally:
        vec.close()
    assert [r.seed for r in res] == [rec.seed for rec in expert_records]
    for r, rec in zip(res, expert_records, strict=True):
        assert r.hidden_state == pytest.approx(rec.hidden_state.tolist(), abs=1e-7)
        assert r.success == bool(rec.success)
        if rec.success:  # the same trajectory, ended by the env's termination on success
            assert r.steps == r.success_step == len(rec)
            assert r.peak_contact_force == pytest.approx(float(rec.contact_force.max()), rel=1e-6)
            assert r.mean_contact_force == pytest.approx(float(rec.contact_force.mean()), rel=1e-5)
            assert r.sim_time_s == pytest.approx(0.1 * len(rec))


def test_success_counting_masked_expert(expert_records: list[Any]) -> None:
    seeds = rollout.eval_seeds(EVAL_SEED, 5)  # 5 episodes, waves of 2: the last wave's extra env is dropped
    vec = rollout.make_vector_env("door_open", 2)
    try:
        res = rollout.run_episodes(MaskedExpert(), vec, seeds, progress=False)
    finally:
        vec.close()
    assert [r.seed for r in res] == seeds and [r.episode_index for r in res] == list(range(5))
    by_seed = {rec.seed: bool(rec.success) for rec in expert_records}
    assert all(by_seed[s] for s in seeds[:4] if s % 2 == 0), "fixture: the expert should solve these seeds"
    for r in res:
        if r.seed % 2 == 1:
            assert not r.success and r.success_step is None
            assert r.steps == 100 and r.metrics["final_hinge_angle"] < 0.1  # ran to the step limit, door shut
        elif r.seed in by_seed:
            assert r.success == by_seed[r.seed]
    k = sum(r.success for r in res)
    assert k == sum(s % 2 == 0 for s in seeds)
    summ = rollout.summarize(res, wall_s=1.0)
    assert summ["successes"] == k and summ["n_episodes"] == 5
    lo, hi = SuccessRate.of(k, 5).low, SuccessRate.of(k, 5).high
    assert (summ["ci95_low"], summ["ci95_high"]) == (lo, hi)
    assert summ["summary"].startswith(f"success {k}/5 = {100 * k / 5:.1f}% [95% CI ")


def test_cli_expert_writes_json_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ev"
    rc = ev.main(
        ["--expert", "--env", "door_open", "--episodes", "3", "--seed", "0", "--n-envs", "2",
         "--output-dir", str(out), "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    stdout = capsys.readouterr().out
    assert re.search(r"success 3/3 = 100\.0% \[95% CI 43\.9, 100\.0\]", stdout), stdout
    info = json.loads((out / "eval_info.json").read_text())
    assert info["summary"]["successes"] == 3 and info["config"]["policy"] == "expert"
    row = info["episodes"][0]
    assert set(row) >= {
        "seed", "hidden_state", "success", "steps", "sim_time_s", "wall_time_s", "mean_contact_force",
        "peak_contact_force", "sim_unstable",
    }  # fmt: skip
    assert [r["seed"] for r in info["episodes"]] == [schema.EVAL_SEED_BASE + j for j in range(3)]
    assert row["peak_contact_force"] >= row["mean_contact_force"] > 0
    table = (out / "eval_table.md").read_text()
    assert table.count(f"| {schema.EVAL_SEED_BASE + 2} |") == 1 and "95% Wilson CI" in table


# ── held-out seeds ──────────────────────────────────────────────────────────────────────────────────────


def test_eval_seeds_disjoint_from_recording_seeds(recorded_root: Path) -> None:
    used = rollout.recorded_seeds(recorded_root)
    rows = schema.read_episode_sidecar(recorded_root)
    assert {int(r["seed"]) for r in rows} <= used and min(used) == 0
    rollout.check_disjoint(rollout.eval_seeds(0, 200), recorded_root)  # no error
    assert not used & set(rollout.eval_seeds(0, 10_000))
    # record's largest possible range for N episodes at --seed s is [s, s + 3N + 10); eval starts at the base
    assert min(rollout.eval_seeds(0, 1)) > 0 + 3 * 10_000 + 10
    with pytest.raises(rollout.EvalError, match=re.escape("--seed -1, expected >= 0")):
        rollout.eval_seeds(-1, 5)


def test_refuses_overlapping_seeds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "ds"
    (root / "meta").mkdir(parents=True)
    base = schema.EVAL_SEED_BASE
    rows = [{"episode_index": i, "seed": base + 10 + i, "success": True} for i in range(3)]
    (root / schema.EPISODES_SIDECAR).write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(
        rollout.EvalError, match=re.escape(f"3 evaluation seed(s) ({base + 10}, {base + 11}, ")
    ):
        rollout.check_disjoint(rollout.eval_seeds(0, 50), root)
    rollout.check_disjoint(rollout.eval_seeds(13, 50), root)
    # the CLI finds the dataset through the checkpoint's train_config.json and refuses before any rollout
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(root)}}))
    rc = ev.main(["--policy.path", str(ckpt), "--episodes", "20", "--seed", "5", "--output-dir",
                  str(tmp_path / "o")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1
    assert "were used to record the training dataset" in err and "pass --seed 13 or higher" in err
    assert not (tmp_path / "o").exists()
    rc = ev.main(["--expert", "--dataset-root", str(root), "--episodes", "20", "--seed", "0"])
    assert rc == 1
    # a checkpoint whose training dataset is not on this machine: refused, unless --no-seed-check
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(tmp_path / "gone")}}))
    with pytest.raises(rollout.EvalError, match=re.escape(f"training dataset {tmp_path / 'gone'} not found")):
        evaluation.evaluate(evaluation.EvalConfig(policy_path=str(ckpt), episodes=2, seed=0, progress=False))


def test_a_checkpoint_is_refused_for_a_task_it_was_not_trained_on(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    (root / "meta").mkdir(parents=True)
    (root / schema.DATASET_SIDECAR).write_text(json.dumps({"env": "snap_on", "seed": 0, "attempts": 3}))
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(root)}}))
    out = tmp_path / "o"
    msg = re.escape(
        f"was trained on snap_on (its dataset {root}), not on --env door_open: pass --env snap_on"
    )
    with pytest.raises(rollout.EvalError, match=msg):
        evaluation.evaluate(
            evaluation.EvalConfig(policy_path=str(ckpt), env="door_open", episodes=2, output_dir=str(out))
        )
    assert not out.exists()  # refused before anything is loaded or written
    assert tasks.recorded_task(root) == "snap_on"
    (root / schema.DATASET_SIDECAR).write_text(json.dumps({"created_by": "convert"}))
    assert tasks.recorded_task(root) is None  # a dataset that does not say: not checked


# ── agreement with lerobot-eval ─────────────────────────────────────────────────────────────────────────


@pytest.mark.slow
def test_lerobot_eval_agreement_replay_policy(tmp_path: Path, replay_ckpt: tuple[Path, list]) -> None:
    ckpt, expected = replay_ckpt
    assert expected == [True, True, False, True], "fixture: the expert should solve these seeds"
    ours = _ours(ckpt, tmp_path / "ours")
    assert [r["success"] for r in ours["episodes"]] == expected
    assert (
        ours["seeds"]["lerobot_eval_equivalent"] == f"--seed={schema.EVAL_SEED_BASE + EVAL_SEED} "
        f"--eval.batch_size={WAVE}"
    )
    theirs = _lerobot_eval(_launcher(import_test_policy=True), ckpt, tmp_path / "lerobot", async_envs=True)
    assert theirs == expected


@pytest.mark.slow
def test_lerobot_eval_agreement_on_the_snap_on(tmp_path: Path) -> None:
    """`lerobot-eval --env.type=snap_on` gives seq2seq-eval's outcome for every seed (the replayed expert
    mounts the socket in episodes 0, 1, 3; holding still fails episode 2)."""
    ckpt, expected = _replay_checkpoint(_expert_records("snap_on"), tmp_path / "replay")
    assert expected == [True, True, False, True], "fixture: the expert should solve these seeds"
    ours = _ours(ckpt, tmp_path / "ours", task="snap_on")
    assert [r["success"] for r in ours["episodes"]] == expected
    theirs = _lerobot_eval(_launcher(import_test_policy=True), ckpt, tmp_path / "lerobot", task="snap_on")
    assert theirs == expected


@pytest.mark.slow
def test_lerobot_eval_agreement_randomized(tmp_path: Path, replay_ckpt: tuple[Path, list]) -> None:
    """`--env.randomize` reaches lerobot-eval's envs as `--randomize` reaches seq2seq-eval's: with a
    replay that holds still where the first observed force is large, the sensor bias changes the outcomes
    (so neither side can have dropped it) and both harnesses give the same ones per seed."""
    ckpt, clean = replay_ckpt
    cfg = EvalReplayConfig.from_pretrained(ckpt)
    cfg.hold_above_force = 2.0  # N; clean, the first force is 0
    closed_loop = tmp_path / "closed_loop"
    policy = EvalReplayPolicy.from_pretrained(ckpt, config=cfg)
    policy.save_pretrained(closed_loop)
    save_processors(cfg, closed_loop)
    ours = evaluation.evaluate(
        evaluation.EvalConfig(
            policy_path=str(closed_loop), episodes=N_AGREE, seed=EVAL_SEED, n_envs=WAVE, randomize="bias",
            output_dir=str(tmp_path / "ours"), progress=False,
        )
    )  # fmt: skip
    outcomes = [r["success"] for r in ours["episodes"]]
    assert outcomes != clean and any(outcomes), f"fixture: bias should fail some seeds, got {outcomes}"
    theirs = _lerobot_eval(
        _launcher(import_test_policy=True), closed_loop, tmp_path / "lerobot", ("--env.randomize=bias",)
    )
    assert theirs == outcomes


@pytest.mark.slow
def test_lerobot_eval_agreement_seq2seq_checkpoint(tmp_path: Path, seq2seq_ckpt: Path) -> None:
    ours = _ours(seq2seq_ckpt, tmp_path / "ours")  # also checks the seeds against the recorded dataset
    assert ours["seeds"]["checked_against_dataset"] == str(
        json.loads((seq2seq_ckpt / "train_config.json").read_text())["dataset"]["root"]
    )
    theirs = _lerobot_eval(_launcher(import_test_policy=False), seq2seq_ckpt, tmp_path / "lerobot")
    assert theirs == [r["success"] for r in ours["episodes"]]


@pytest.mark.slow
def test_async_vector_env_gives_the_same_episodes() -> None:
    """Workers of an AsyncVectorEnv must register the env themselves; an episode depends on its seed only,
    not on the wave size or the vector-env kind."""
    seeds = rollout.eval_seeds(0, 2)
    rows = []
    for n_envs, use_async in ((1, False), (2, True)):
        vec = rollout.make_vector_env("door_open", n_envs, use_async=use_async)
        try:
            res = rollout.run_episodes(rollout.ExpertPolicy(), vec, seeds, progress=False)
        finally:
            vec.close()
        rows.append([(r.seed, r.success, r.steps, r.peak_contact_force, r.hidden_state) for r in res])
    assert rows[0] == rows[1]


# ── run-time settings of the policy config (--policy.set) ───────────────────────────────────────────────


@pytest.mark.slow
def test_policy_set_reaches_the_policy_and_the_record(seq2seq_ckpt: Path, tmp_path: Path) -> None:
    from lerobot_seq2seq import model_card

    loaded = checkpoints.LeRobotPolicy(seq2seq_ckpt, "door_open", overrides={"observation_latency_steps": 2})
    assert loaded.policy.config.observation_latency_steps == 2
    assert checkpoints.LeRobotPolicy(seq2seq_ckpt, "door_open").policy.config.observation_latency_steps == 0
    cfg = evaluation.EvalConfig(
        policy_path=str(seq2seq_ckpt), episodes=2, n_envs=2, progress=False, randomize="latency",
        policy_overrides=rollout.parse_overrides(["observation_latency_steps=1"]), update_card=False,
    )  # fmt: skip
    out = evaluation.evaluate(cfg)
    assert out["config"]["policy_overrides"] == {"observation_latency_steps": 1}
    e = model_card.Evaluation.from_eval_output(out)
    assert e.policy_settings == {"observation_latency_steps": 1}
    plain = model_card.Evaluation.from_eval_output(
        {**out, "config": {**out["config"], "policy_overrides": {}}}
    )
    assert e.settings() != plain.settings()  # a result with the setting does not replace one without it
    assert "latency; policy observation_latency_steps=1" in model_card.evaluation_section([e])
    # a caller-built policy is used as built: its settings must be the config's (else the record would lie)
    with pytest.raises(
        rollout.EvalError, match=r"policy_overrides \{'observation_latency_steps': 1\} but the "
    ):
        evaluation.evaluate(cfg, policy=checkpoints.LeRobotPolicy(seq2seq_ckpt, "door_open"))
    matching = checkpoints.LeRobotPolicy(
        seq2seq_ckpt, "door_open", overrides={"observation_latency_steps": 1}
    )
    again = evaluation.evaluate(cfg, policy=matching)
    assert [e["success"] for e in again["episodes"]] == [e["success"] for e in out["episodes"]]
    assert [e["mean_contact_force"] for e in again["episodes"]] == [
        e["mean_contact_force"] for e in out["episodes"]
    ]


def test_policy_set_refuses_what_the_config_does_not_take(
    seq2seq_ckpt: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(
        rollout.EvalError, match=r"--policy.set colour, latency: not fields of .*Seq2SeqConfig"
    ):
        checkpoints.LeRobotPolicy(seq2seq_ckpt, "door_open", overrides={"colour": 1, "latency": 2})
    with pytest.raises(rollout.EvalError, match="observation_latency_steps=-1 is invalid"):
        checkpoints.LeRobotPolicy(seq2seq_ckpt, "door_open", overrides={"observation_latency_steps": -1})
    assert rollout.parse_overrides(["a=1", "b=[0.5, 1]", "c=true", "d=mode"]) == {
        "a": 1, "b": [0.5, 1], "c": True, "d": "mode",
    }  # fmt: skip
    with pytest.raises(rollout.EvalError, match="'x', '=1': expected KEY=VALUE"):
        rollout.parse_overrides(["x", "=1", "y=2"])
    with pytest.raises(rollout.EvalError, match="not to the expert"):
        expert = evaluation.EvalConfig(policy_path=rollout.EXPERT, episodes=1, n_envs=1, progress=False,
                                       policy_overrides={"observation_latency_steps": 1})  # fmt: skip
        evaluation.evaluate(expert)
    assert ev.main(["--policy.path", str(seq2seq_ckpt), "--episodes", "1", "--policy.set", "nope"]) != 0
    assert "expected KEY=VALUE" in capsys.readouterr().err

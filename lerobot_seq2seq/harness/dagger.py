"""DAgger collection, the paper's Fig. 2 (`seq2seq-dagger`, docs/dagger.md): the policy explores and
plans, the expert corrects the skills that fail, every pair goes into the LeRobot dataset, and the policy
is fine-tuned on it. `run_dagger(DaggerConfig(...))` runs it; the trainer, the learner and the expert are
plug-ins (`Trainer`, `Learner`, `ExpertPlugin`). This module owns the loop (`Dagger`), its settings and
state (`DaggerConfig`, `DaggerState`, the state file and the log), the plug-ins (`oracle_expert`,
`teleop_expert`, `Seq2SeqLearner`, `LeRobotTrainer`) and the rollouts (`roll_out_learner`,
`expert_skill_from`); the command line is lerobot_seq2seq/scripts/dagger.py. The option names below are
the command's (`--initial-explorations` is `DaggerConfig.initial_explorations`).

The loop (paper Sec. IV, "After the initial exploration demonstrations the target pose is randomized ..."):

1. `--initial-explorations` N expert demonstrations, exploration then skill (`run_expert_episode`, the
   expert plug-in's pair), start the dataset. Their explorations are the policy's exploration bank: a
   policy fine-tuned from a checkpoint keeps the checkpoint's bank, so the bank stays these N explorations
   throughout, as in the paper. (Departure: the paper's person gives explorations only; a first policy
   needs skills to train on, so the expert's skills come with them.)
2. Seq2Seq is trained on them with lerobot-train (`configs/<task>_seq2seq.json`, `--initial-steps`).
3. Each iteration draws a new hidden pose (the next seed); the current policy replays an exploration from
   its bank, encodes what it felt, plans and executes its skill. If the task succeeds, (exploration,
   policy skill) is added, as the paper does. If not, the env is put back into the state saved just before
   the skill (`get_state` / `set_state`, bit-exact) and the expert executes the skill from there;
   (exploration, expert skill) is added. Each episode's sidecar row says which (`skill_source`: "policy" or
   "expert"; `exploration_source`, `dagger_iteration`, `policy_success`). The last checkpoint is then
   fine-tuned on the whole grown dataset (`lerobot-train --policy.path=<it> --dataset.root=<root>`,
   `--finetune-steps`), the same training code as every other run.
4. It stops after `--stop-after` consecutive policy successes (without a last fine-tune: the checkpoint
   that earned the streak is the result) or when the dataset holds `--max-demos` episodes (after a last
   fine-tune on all of them).

Interaction steps count every env step: the initial demonstrations (failed expert attempts included), the
policy's explorations and skills (failed ones included) and the expert's corrections.

Seeds: the poses are drawn with seeds `--seed`, `--seed` + 1, ... (one per attempt, as `record` does), far
below `schema.EVAL_SEED_BASE`; the dataset's `meta/seq2seq_info.json` holds the whole range (`seed`,
`attempts`), so `seq2seq-eval` refuses evaluation seeds that were used here.

Files: the dataset at `--root` (a valid LeRobot v3 dataset after every iteration: each appended episode is
checkpointed at once, and `validate` runs after every iteration unless `--no-validate`); in `--output-dir`:
`dagger_state.json` (iteration, seeds used, demos, consecutive successes, interaction steps, the latest
checkpoint), `dagger_log.csv` (one row per iteration: the data of the success-vs-interaction-steps plot),
`train/demos_NNN/` (lerobot-train's output after NNN demos; `train/demos_NNN.log` its log).

Resuming (`--resume`): the dataset's checkpoint record holds the loop's state, written in the same atomic
step as each episode, so an interruption anywhere loses at most the iteration in progress (redone with the
same seed) or the training in progress (redone); training progress is read from `dagger_state.json`.

The expert is a plug-in behind the `Expert` interface (sim_envs/experts/base.py): `--expert oracle` (the
task's scripted exploration and oracle skill, default) or `--expert keyboard|gamepad`, a person through
LeRobot's teleoperators (lerobot_seq2seq/teleop_expert.py, with its limits). `DaggerConfig.train_args`
(the command's unknown `--key=value` arguments, e.g. `--policy.dim_model=64`) go to every lerobot-train run.

The Seq2Seq model's module (torch, LeRobot: seconds) is imported where a learner is loaded, the dataset
validator (pandas) where the dataset is validated, so that the command's `--help` stays fast.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Final, Protocol

import numpy as np

from dataset_tools import schema
from dataset_tools.episode import Episode, episode_problems
from dataset_tools.errors import raise_if
from dataset_tools.writer import EpisodeWriter, checkpoint_extra, restore_checkpoint, write_text_atomic
from lerobot_seq2seq.harness.checkpoints import LeRobotPolicy
from lerobot_seq2seq.harness.tasks import task_spec
from lerobot_seq2seq.harness.training import config_for, train
from lerobot_seq2seq.teleop_expert import TeleopExpert, make_teleop
from sim_envs.experts import run_expert_episode

STATE_FILE: Final = "dagger_state.json"
LOG_FILE: Final = "dagger_log.csv"
LOG_COLUMNS: Final = (
    "iteration", "seed", "demos", "trained_on", "source", "success", "rolling_success",
    "consecutive_successes", "interaction_steps",
)  # fmt: skip
CHECKPOINT_KEY: Final = "dagger"  # the key of the loop's state in the dataset's checkpoint record
SOURCES: Final = ("policy", "expert", "none")  # whose skill an iteration added ("none": nothing added)
EXPERTS: Final = ("oracle", "keyboard", "gamepad")  # --expert: the sim oracle, or a person (teleop_expert.py)


class DaggerError(RuntimeError):
    """A DAgger run that cannot go on as asked; the message says what to change."""


# ── configuration and state ──────────────────────────────────────────────────────────────────────────────


@dataclass
class DaggerConfig:
    """The settings of one run, checked on construction (a DaggerError lists what is wrong); each field is
    the command's option of the same name (`initial_explorations`: `--initial-explorations`)."""

    env: str
    root: Path
    output_dir: Path
    initial_explorations: int = 5
    max_demos: int = 50
    stop_after: int = 10
    seed: int = 0
    initial_steps: int = 1500
    finetune_steps: int = 300
    # After the stop: a policy trained from scratch on the whole collected dataset for this many steps is
    # the result (None: --initial-steps; 0: the last fine-tuned checkpoint is). The fine-tunes are cheap
    # enough to collect with, but measured on the door the final retraining is much better (docs/dagger.md).
    final_steps: int | None = None
    batch_size: int | None = None  # None: the training config's
    config: Path | None = None  # None: configs/<env>_seq2seq.json
    train_args: tuple[str, ...] = ()  # more `--key=value` for every lerobot-train run
    rolling_window: int = 10
    validate: bool = True
    resume: bool = False
    overwrite: bool = False
    progress: bool = True
    expert: str = "oracle"

    def __post_init__(self) -> None:
        self.root, self.output_dir = Path(self.root).absolute(), Path(self.output_dir).absolute()
        problems = []
        for name in (
            "initial_explorations",
            "stop_after",
            "initial_steps",
            "finetune_steps",
            "rolling_window",
        ):
            if int(getattr(self, name)) < 1:
                problems.append(f"--{name.replace('_', '-')} {getattr(self, name)}, expected >= 1")
        if self.final_steps is not None and self.final_steps < 0:
            problems.append(f"--final-steps {self.final_steps}, expected >= 0 (0: no final retraining)")
        if self.max_demos <= self.initial_explorations:
            problems.append(
                f"--max-demos {self.max_demos}, expected more than --initial-explorations "
                f"{self.initial_explorations} (DAgger adds demos after the initial ones)"
            )
        if self.batch_size is not None and self.batch_size < 1:
            problems.append(f"--batch-size {self.batch_size}, expected >= 1")
        if self.seed < 0 or self.seed + self.max_attempts() >= schema.EVAL_SEED_BASE:
            problems.append(
                f"--seed {self.seed}: the run may use seeds up to {self.seed + self.max_attempts()}, "
                f"expected them in [0, {schema.EVAL_SEED_BASE}) (evaluation seeds start at EVAL_SEED_BASE)"
            )
        if self.expert not in EXPERTS:
            problems.append(f"--expert {self.expert!r}, expected one of {', '.join(EXPERTS)}")
        bad = [a for a in self.train_args if not (a.startswith("--") and "=" in a)]
        if bad:
            problems.append(
                f"lerobot-train arguments {bad}: expected --key=value (e.g. --policy.dim_model=64)"
            )
        if problems:
            raise DaggerError("invalid settings: " + "; ".join(problems))

    def final_training_steps(self) -> int:
        return self.initial_steps if self.final_steps is None else self.final_steps

    def initial_attempts(self) -> int:
        """Expert attempts allowed for the initial demos (failures are skipped, as `record` skips them)."""
        return 3 * self.initial_explorations + 10

    def max_iterations(self) -> int:
        """DAgger iterations allowed: an iteration adds nothing when the expert's correction fails too."""
        return 3 * self.max_demos + 10

    def max_attempts(self) -> int:
        return self.initial_attempts() + self.max_iterations()


@dataclass
class DaggerState:
    """Where a run is; saved with every dataset checkpoint and in `dagger_state.json`."""

    env: str
    seed: int
    initial_explorations: int
    next_seed: int  # seeds [seed, next_seed) have been drawn
    demos: int = 0  # episodes in the dataset
    iteration: int = 0  # DAgger iterations done (0 while collecting the initial demos)
    consecutive_successes: int = 0
    policy_successes: int = 0
    interaction_steps: int = 0
    trained_demos: int = 0  # the number of demos the latest checkpoint was trained on (0: none yet)
    # the latest checkpoint's pretrained_model folder (the final retraining's at the end)
    checkpoint: str | None = None
    collection_checkpoint: str | None = None  # with a final retraining: the last checkpoint that collected
    final: bool = False  # the final retraining is done
    stop_reason: str = ""
    log: list[dict[str, Any]] = field(default_factory=list)  # one row per iteration (dagger_log.csv)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DaggerState:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    def rolling_success(self, window: int) -> float:
        rows = self.log[-window:]
        return float(np.mean([bool(r["success"]) for r in rows])) if rows else float("nan")


def write_log(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write the log rows (`LOG_COLUMNS`) to the CSV at `path`, atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(LOG_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r[k] for k in LOG_COLUMNS})
    write_text_atomic(path, buf.getvalue())


# ── the plug-ins: expert, learner, trainer ──────────────────────────────────────────────────────────────


@dataclass(frozen=True)
class ExpertPlugin:
    """Who demonstrates: factories of the exploration and the skill `Expert` (sim_envs/experts/base.py)."""

    name: str
    make_exploration: Callable[[], Any]
    make_skill: Callable[[], Any]


def oracle_expert(spec: Any) -> ExpertPlugin:
    """The task's scripted exploration and its oracle skill (reads info["hidden_state"])."""
    return ExpertPlugin("oracle", spec.make_exploration, spec.make_skill)


def teleop_expert(kind: str) -> ExpertPlugin:
    """A person through LeRobot's `kind` teleoperator for both phases (lerobot_seq2seq/teleop_expert.py)."""
    try:
        teleop = make_teleop(kind)
    except RuntimeError as exc:
        raise DaggerError(f"--expert {kind}: {exc}") from None
    return ExpertPlugin(kind, lambda: TeleopExpert(teleop), lambda: TeleopExpert(teleop))


@dataclass(frozen=True)
class LearnerStep:
    action: np.ndarray  # (6,)
    phase: float  # schema.PHASE_EXPLORATION or PHASE_SKILL: what this action is part of
    last: bool  # the learner has nothing more to do after this action


class Learner(Protocol):
    """The policy as DAgger drives it, in one env: it explores, then executes a skill it planned."""

    def reset(self) -> None: ...

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> LearnerStep: ...


class Seq2SeqLearner:
    """A Seq2Seq checkpoint, loaded and fed as seq2seq-eval and lerobot-eval do (`LeRobotPolicy`). Its
    `planned_lengths` (set when it plans, after its exploration) tell the phase of each action."""

    def __init__(self, path: str | Path, env_name: str, device: str = "cpu") -> None:
        # the model's module imports torch and LeRobot (seconds): once a policy is loaded, not for --help
        from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy  # noqa: PLC0415

        self._lp = LeRobotPolicy(path, env_name, device)
        if not isinstance(self._lp.policy, Seq2SeqPolicy):
            raise DaggerError(
                f"{path} is a {type(self._lp.policy).__name__} checkpoint, expected a seq2seq one: DAgger "
                "corrects the skill a Seq2Seq policy plans after its exploration"
            )
        self.policy = self._lp.policy
        self._skill_steps = 0

    def reset(self) -> None:
        self.policy.reset()
        self._skill_steps = 0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> LearnerStep:
        action = self._lp.act(np.asarray(obs, np.float32)[None], [info])[0]  # (6,)
        planned = self.policy.planned_lengths  # None until the exploration is over
        if planned is None:
            return LearnerStep(action, schema.PHASE_EXPLORATION, False)
        self._skill_steps += 1
        return LearnerStep(action, schema.PHASE_SKILL, self._skill_steps >= int(planned[0]))


class Trainer(Protocol):
    """Trains (from `init`, a checkpoint, or from scratch when None) into `output_dir` for `steps` steps on
    the dataset; returns the new checkpoint's pretrained_model folder."""

    def __call__(self, output_dir: Path, steps: int, init: Path | None, seed: int) -> Path: ...


@dataclass
class LeRobotTrainer:
    """lerobot-train as every other run uses it (`harness.training.train`), `--policy.path` to fine-tune.
    Each checkpoint gets its own `bank_seed`, so consecutive iterations replay different bank explorations."""

    config: Path
    root: Path
    batch_size: int | None = None
    extra: tuple[str, ...] = ()
    quiet: bool = False

    def __call__(self, output_dir: Path, steps: int, init: Path | None, seed: int) -> Path:
        args = [*self.extra, f"--seed={seed}", f"--policy.bank_seed={seed}"]
        if init is not None:
            args.insert(0, f"--policy.path={init}")
        return train(self.config, self.root, output_dir, steps, self.batch_size, extra=args, quiet=self.quiet)


# ── rollouts ───────────────────────────────────────────────────────────────────────────────────────────


@dataclass
class Frames:
    """Frames of one episode, frame t = the observation before action t (as run_expert_episode records)."""

    states: list[np.ndarray] = field(default_factory=list)  # (18,) each
    actions: list[np.ndarray] = field(default_factory=list)  # (6,) each, the applied (clipped) action
    phases: list[float] = field(default_factory=list)

    def add(self, obs: np.ndarray, info: dict[str, Any], phase: float) -> None:
        self.states.append(np.asarray(obs, np.float32).copy())
        self.actions.append(np.asarray(info["applied_action"], np.float32).copy())
        self.phases.append(float(phase))

    def __len__(self) -> int:
        return len(self.states)

    def head(self, n: int) -> Frames:
        return Frames(self.states[:n], self.actions[:n], self.phases[:n])

    def extend(self, other: Frames) -> Frames:
        return Frames(self.states + other.states, self.actions + other.actions, self.phases + other.phases)


@dataclass
class PreSkill:
    """The env just before the first skill action: what `set_state` restores for the expert."""

    state: Any  # sim_envs.base_env.EnvState
    obs: np.ndarray  # (18,)
    info: dict[str, Any]
    n_exploration: int  # exploration frames before it


@dataclass
class Rollout:
    frames: Frames
    success: bool
    steps: int
    pre_skill: PreSkill | None  # None: the episode ended before the skill began
    hidden_state: np.ndarray  # (3,)


def _copy_info(info: dict[str, Any]) -> dict[str, Any]:
    return {k: np.copy(v) if isinstance(v, np.ndarray) else v for k, v in info.items()}


def roll_out_learner(env: Any, learner: Learner, seed: int) -> Rollout:
    """One episode of the learner in `env` (an unwrapped task env) from `env.reset(seed=seed)`: it stops at
    success, when the learner is done, or when the env ends the episode (unstable, step limit)."""
    obs, info = env.reset(seed=int(seed))
    learner.reset()
    frames, pre, success = Frames(), None, False
    while True:
        step = learner.act(obs, info)
        if step.phase == schema.PHASE_SKILL and pre is None:
            pre = PreSkill(env.get_state(), np.copy(obs), _copy_info(info), len(frames))
        elif step.phase == schema.PHASE_EXPLORATION and pre is not None:
            raise DaggerError(
                "the policy explored again after its skill had started: expected explore, then skill"
            )
        prev = obs
        obs, _, terminated, truncated, info = env.step(step.action)
        frames.add(prev, info, step.phase)
        success = bool(info["is_success"])
        if terminated or truncated or step.last:
            break
    return Rollout(frames, success, len(frames), pre, np.asarray(info["hidden_state"], np.float32))


def expert_skill_from(env: Any, expert: Any, pre: PreSkill, seed: int) -> tuple[Frames, bool]:
    """Put `env` back into the state before the policy's skill and let `expert` execute the skill from
    there; its frames and whether the task succeeded."""
    env.set_state(pre.state)
    obs, info = pre.obs, pre.info
    expert.reset(obs, info, np.random.default_rng([int(seed), 8]))
    frames, success = Frames(), False
    while not expert.done:
        prev = obs
        obs, _, terminated, truncated, info = env.step(expert.act(obs, info))
        frames.add(prev, info, schema.PHASE_SKILL)
        success = success or bool(info["is_success"])
        if terminated or truncated:
            break
    return frames, success


# ── the loop ───────────────────────────────────────────────────────────────────────────────────────────


def _saved_data_state(root: Path) -> DaggerState | None:
    saved = checkpoint_extra(root).get(CHECKPOINT_KEY) if (root / "meta" / "info.json").is_file() else None
    return None if saved is None else DaggerState.from_dict(saved)


def _prepare(cfg: DaggerConfig) -> DaggerState:
    """The state to start from: a fresh one (targets cleared with --overwrite), or the interrupted run's."""
    state_file = cfg.output_dir / STATE_FILE
    fresh = DaggerState(cfg.env, cfg.seed, cfg.initial_explorations, next_seed=cfg.seed)
    if not cfg.resume:
        taken = [p for p in (cfg.root, state_file) if p.exists()]
        if taken and not cfg.overwrite:
            raise DaggerError(
                f"{' and '.join(map(str, taken))} already exist: pass --resume to continue that run, "
                "--overwrite to start over, or choose another --root / --output-dir"
            )
        if cfg.overwrite:  # the dataset, and in the output folder only what a run writes there
            shutil.rmtree(cfg.root, ignore_errors=True)
            shutil.rmtree(cfg.output_dir / "train", ignore_errors=True)
            (cfg.output_dir / LOG_FILE).unlink(missing_ok=True)
        write_text_atomic(state_file, json.dumps(asdict(fresh), indent=2))
        return fresh
    if not state_file.is_file():
        raise DaggerError(f"nothing to resume: no {state_file}; run without --resume to start a run")
    on_file = DaggerState.from_dict(json.loads(state_file.read_text()))
    for k in ("env", "seed", "initial_explorations"):
        if getattr(on_file, k) != getattr(cfg, k):
            raise DaggerError(
                f"--resume with {k}={getattr(cfg, k)!r}, but the run in {cfg.output_dir} used "
                f"{k}={getattr(on_file, k)!r}: pass the same options"
            )
    data = _saved_data_state(cfg.root) if cfg.root.exists() else None
    if data is None:  # nothing was checkpointed: what is at the root (if anything) holds no saved episode
        if on_file.demos:
            raise DaggerError(
                f"{state_file} says {on_file.demos} demos were saved, but {cfg.root} has no DAgger "
                "checkpoint: is --root the run's dataset?"
            )
        if cfg.root.exists():
            shutil.rmtree(cfg.root)
        return fresh
    if data.demos < on_file.demos:
        raise DaggerError(
            f"{cfg.root} holds {data.demos} demos but {state_file} says {on_file.demos}: the dataset is not "
            "this run's (or was rolled back by hand); start over with --overwrite"
        )
    if data.demos == on_file.demos:  # training may have gone further than the last dataset checkpoint
        data.trained_demos, data.checkpoint = on_file.trained_demos, on_file.checkpoint
        data.collection_checkpoint, data.final = on_file.collection_checkpoint, on_file.final
    return data


class Dagger:
    """One DAgger run (see the module docstring); `run()` goes until a stop rule holds."""

    def __init__(
        self,
        cfg: DaggerConfig,
        trainer: Trainer | None = None,
        make_learner: Callable[[Path], Learner] | None = None,
        expert: ExpertPlugin | None = None,
    ) -> None:
        self.cfg = cfg
        self.spec = task_spec(cfg.env)
        if expert is None:
            expert = oracle_expert(self.spec) if cfg.expert == "oracle" else teleop_expert(cfg.expert)
        self.expert = expert
        if trainer is None:
            config = cfg.config or config_for(self.spec.name)
            trainer = LeRobotTrainer(config, cfg.root, cfg.batch_size, cfg.train_args, quiet=not cfg.progress)
        self.trainer = trainer
        self.make_learner = make_learner or (lambda path: Seq2SeqLearner(path, self.spec.name))
        self.state = _prepare(cfg)
        self.writer = EpisodeWriter(
            cfg.root, task=self.spec.task, repo_id=f"local/{cfg.root.name}", with_hidden_state=True
        )
        if self.writer.num_episodes != self.state.demos:
            raise DaggerError(
                f"{cfg.root} holds {self.writer.num_episodes} episodes, its DAgger checkpoint says "
                f"{self.state.demos}: expected the dataset this run wrote; start over with --overwrite"
            )
        self._learner: tuple[str, Learner] | None = None

    # ---- persistence --------------------------------------------------------------------------------------

    def _dataset_info(self) -> dict[str, Any]:
        s = self.state
        return {
            "created_by": "seq2seq-dagger",
            "env": s.env,
            "seed": s.seed,
            "attempts": s.next_seed - s.seed,  # seeds [seed, seed + attempts) drawn: held out of evaluation
            "repo_id": f"local/{self.cfg.root.name}",
            "dagger": {k: v for k, v in asdict(s).items() if k != "log"},
        }

    def _save_state_file(self) -> None:
        write_text_atomic(self.cfg.output_dir / STATE_FILE, json.dumps(asdict(self.state), indent=2))
        write_log(self.cfg.output_dir / LOG_FILE, self.state.log)

    def _commit(self, episodes: Sequence[Episode]) -> None:
        """Append `episodes` and checkpoint the dataset with the state in one step, then the state file and
        the log; validate the dataset (unless --no-validate)."""
        try:
            for ep in episodes:
                self.writer.add(ep)
        except BaseException:  # interrupted inside LeRobot's save: back to the last checkpoint
            self.writer.abort()
            restore_checkpoint(self.cfg.root)
            raise
        self.writer.checkpoint(self._dataset_info(), extra={CHECKPOINT_KEY: asdict(self.state)})
        self._save_state_file()
        if self.cfg.validate and self.state.demos:
            from dataset_tools.validate import validate  # noqa: PLC0415  pandas (~0.5 s): not for --help

            raise_if(validate(self.cfg.root).problems, f"the DAgger dataset {self.cfg.root} is not valid")

    # ---- steps --------------------------------------------------------------------------------------------

    def _say(self, text: str) -> None:
        if self.cfg.progress:
            print(f"[dagger {self.spec.name}] {text}", flush=True)

    def _episode(self, frames: Frames, hidden: np.ndarray, seed: int, extra: dict[str, Any]) -> Episode:
        ep = Episode(
            states=np.stack(frames.states).astype(np.float32),  # (T, 18)
            actions=np.stack(frames.actions).astype(np.float32),  # (T, 6)
            phases=np.asarray(frames.phases, np.float32),  # (T,)
            hidden_state=np.asarray(hidden, np.float32),  # (3,)
            success=True,
            seed=int(seed),
            task=self.spec.task,
            source=f"{self.spec.name}:seed={seed}",
            extra=extra,
        )
        return ep

    def collect_initial(self, env: Any) -> None:
        """The first expert demonstrations (exploration + skill), saved in one checkpoint."""
        s, cfg = self.state, self.cfg
        episodes: list[Episode] = []
        while s.demos + len(episodes) < cfg.initial_explorations:
            if s.next_seed - s.seed >= cfg.initial_attempts():
                raise DaggerError(
                    f"only {len(episodes)} of {cfg.initial_explorations} initial demos after "
                    f"{s.next_seed - s.seed} expert attempts: the expert fails too often"
                )
            seed = s.next_seed
            s.next_seed += 1
            rec = run_expert_episode(env, seed, self.expert.make_exploration(), self.expert.make_skill())
            s.interaction_steps += len(rec)
            extra = {"skill_source": "expert", "exploration_source": "expert", "dagger_iteration": 0}
            ep = self._episode(
                Frames(list(rec.states), list(rec.actions), [float(p) for p in rec.phases]),
                rec.hidden_state, seed, extra
            )  # fmt: skip
            if rec.success and not episode_problems(ep, 0):
                episodes.append(ep)
        s.demos += len(episodes)
        self._commit(episodes)
        self._say(f"{s.demos} initial expert demos, {s.interaction_steps:,} interaction steps")

    def train(self) -> None:
        """Train (the first time) or fine-tune the latest checkpoint on the whole dataset."""
        s, cfg = self.state, self.cfg
        out = cfg.output_dir / "train" / f"demos_{s.demos:03d}"
        if out.exists():  # an interrupted training of this size: redo it
            shutil.rmtree(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        first = s.checkpoint is None
        steps = cfg.initial_steps if first else cfg.finetune_steps
        how = "training" if first else f"fine-tuning {s.checkpoint}"
        self._say(f"{how} on {s.demos} demos for {steps} steps -> {out}")
        init = None if first else Path(str(s.checkpoint))
        ckpt = self.trainer(out, steps, init, 1000 + 1000 * cfg.seed + s.demos)
        s.trained_demos, s.checkpoint = s.demos, str(ckpt)
        self._save_state_file()

    def train_final(self) -> None:
        """After the stop: a policy trained from scratch on the whole dataset (config.final_steps) replaces
        the last fine-tuned one as the run's result; that one stays `collection_checkpoint`."""
        s, cfg = self.state, self.cfg
        out = cfg.output_dir / "train" / "final"
        if out.exists():  # an interrupted final training: redo it
            shutil.rmtree(out)
        steps = cfg.final_training_steps()
        self._say(f"final training from scratch on all {s.demos} demos for {steps} steps -> {out}")
        ckpt = self.trainer(out, steps, None, 2_000_000 + 1000 * cfg.seed + s.demos)
        s.collection_checkpoint, s.checkpoint, s.final = s.checkpoint, str(ckpt), True
        s.trained_demos = s.demos
        self._save_state_file()
        self._say(f"final checkpoint {s.checkpoint} (collected with {s.collection_checkpoint})")

    def _learner_for(self, checkpoint: str) -> Learner:
        if self._learner is None or self._learner[0] != checkpoint:
            self._learner = (checkpoint, self.make_learner(Path(checkpoint)))
        return self._learner[1]

    def iterate(self, env: Any) -> dict[str, Any]:
        """One DAgger iteration: a new pose, the policy's attempt, the expert's correction if it failed."""
        s, cfg = self.state, self.cfg
        assert s.checkpoint is not None
        seed = s.next_seed
        s.next_seed += 1
        s.iteration += 1
        learner = self._learner_for(s.checkpoint)
        roll = roll_out_learner(env, learner, seed)
        steps, frames, source = roll.steps, None, "none"
        succeeded = roll.success and roll.pre_skill is not None
        if succeeded:
            frames, source = roll.frames, "policy"
        elif roll.pre_skill is not None:
            fix, ok = expert_skill_from(env, self.expert.make_skill(), roll.pre_skill, seed)
            steps += len(fix)
            if ok:
                frames, source = roll.frames.head(roll.pre_skill.n_exploration).extend(fix), "expert"
        episodes = []
        if frames is not None:
            extra = {
                "skill_source": source,
                "exploration_source": "policy",
                "dagger_iteration": s.iteration,
                "policy_success": succeeded,
            }
            episodes.append(self._episode(frames, roll.hidden_state, seed, extra))
        s.demos += len(episodes)
        s.interaction_steps += steps
        s.consecutive_successes = s.consecutive_successes + 1 if succeeded else 0
        s.policy_successes += int(succeeded)
        row: dict[str, Any] = {
            "iteration": s.iteration,
            "seed": seed,
            "demos": s.demos,
            "trained_on": s.trained_demos,
            "source": source,
            "success": int(succeeded),
            "rolling_success": 0.0,
            "consecutive_successes": s.consecutive_successes,
            "interaction_steps": s.interaction_steps,
        }
        s.log.append(row)
        row["rolling_success"] = round(s.rolling_success(cfg.rolling_window), 4)
        self._commit(episodes)
        what = {"policy": "policy succeeded", "expert": "policy failed -> expert skill"}.get(
            source,
            "policy failed, expert failed too: nothing added"
            if roll.pre_skill
            else "no skill: nothing added",
        )
        n = min(len(s.log), cfg.rolling_window)
        self._say(
            f"iteration {s.iteration} (seed {seed}): {what} | demos {s.demos}/{cfg.max_demos} | rolling "
            f"success {100 * row['rolling_success']:.0f}% (last {n}) | streak {s.consecutive_successes}/"
            f"{cfg.stop_after} | interaction steps {s.interaction_steps:,}"
        )
        return row

    def _stop(self, reason: str) -> None:
        self.state.stop_reason = reason
        self._commit([])
        s = self.state
        self._say(
            f"stopped: {reason}; {s.demos} demos ({s.policy_successes} policy successes in {s.iteration} "
            f"iterations), {s.interaction_steps:,} interaction steps; checkpoint {s.checkpoint}"
        )

    def run(self) -> DaggerState:
        s, cfg = self.state, self.cfg
        env = self.spec.make_env()
        task_env = env.unwrapped  # get_state / set_state, and the env's own step limit (no TimeLimit copy)
        try:
            if s.iteration == 0 and s.demos < cfg.initial_explorations:
                self.collect_initial(task_env)
            while True:
                if s.consecutive_successes >= cfg.stop_after:
                    self._stop(f"{s.consecutive_successes} consecutive policy successes")
                    break
                if s.trained_demos < s.demos or s.checkpoint is None:
                    self.train()
                if s.demos >= cfg.max_demos:
                    self._stop(f"{s.demos} demos (--max-demos {cfg.max_demos})")
                    break
                if s.iteration >= cfg.max_iterations():
                    raise DaggerError(
                        f"{s.iteration} iterations added only {s.demos} demos: the expert's corrections fail "
                        "too often; check the expert"
                    )
                self.iterate(task_env)
        finally:
            env.close()
        if cfg.final_training_steps() > 0 and not s.final:
            self.train_final()
        return s


def run_dagger(
    cfg: DaggerConfig,
    trainer: Trainer | None = None,
    make_learner: Callable[[Path], Learner] | None = None,
    expert: ExpertPlugin | None = None,
) -> DaggerState:
    """Run (or resume, `cfg.resume`) DAgger until a stop rule holds; the final state."""
    return Dagger(cfg, trainer, make_learner, expert).run()

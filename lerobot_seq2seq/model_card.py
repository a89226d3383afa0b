"""Model cards of our checkpoints: `README.md` in `pretrained_model/`, through LeRobot's card mechanism.

LeRobot builds a checkpoint's card with `PreTrainedPolicy.generate_model_card(...)` when it pushes it
(`push_model_to_hub`, `--policy.push_to_hub`) and saves it as README.md. Our policies (`ModelCardMixin`)
override that method to build this plugin's card (`templates/model_card.md`: the paper, the task, the
dataset, the config, the training settings, the evaluations), and also write it on every save
(`_save_pretrained`), so a checkpoint folder describes itself before it is pushed.

What a card says comes from `CardFacts`, kept in the card's YAML metadata (`seq2seq`), so that a card can be
rewritten from what it said: a policy loaded from a checkpoint keeps its card's facts, and `seq2seq-eval`
rewrites a card with its result (`record_evaluation`). Results are kept in `seq2seq_evaluations`, one per
evaluation setting (task, episodes, seed, randomization, wrench ablation, fixed pose), and shown between
`EVAL_BEGIN` and `EVAL_END`. A card that is not ours keeps its text: only that section is replaced (or added).

What the policy cannot know when it is saved is left out, not guessed: lerobot-train writes
`train_config.json` after the weights, so a freshly trained checkpoint's card has no training settings until
it is evaluated or pushed (both read them).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import tempfile
from dataclasses import dataclass, field
from enum import Enum
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from huggingface_hub import ModelCard, ModelCardData, is_offline_mode
from huggingface_hub.errors import OfflineModeIsEnabled
from lerobot.distributed import is_main_process

from dataset_tools import schema

if TYPE_CHECKING:  # the mixin is typed as the LeRobot policy it is mixed into
    from lerobot.policies.pretrained import PreTrainedPolicy as _PolicyBase
else:
    _PolicyBase = object

CARD_FILE = "README.md"
TRAIN_CONFIG_FILE = "train_config.json"  # what lerobot-train writes beside the weights
FACTS_KEY = "seq2seq"  # YAML metadata: the facts the card is written from
EVALUATIONS_KEY = "seq2seq_evaluations"  # YAML metadata: seq2seq-eval's results
EVAL_BEGIN = "<!-- seq2seq-eval:begin (written by seq2seq-eval; edits between these markers are replaced) -->"
EVAL_END = "<!-- seq2seq-eval:end -->"
TAGS = ("robotics", "lerobot", "seq2seq", "tactile")
LICENSE = "apache-2.0"
logger = logging.getLogger(__name__)

PAPER: dict[str, str] = {
    "title": "Seq2Seq Imitation Learning for Tactile Feedback-based Manipulation",
    "short": "Yang et al., ICRA 2023",
    "url": "https://arxiv.org/abs/2303.02646",
    "bibtex": """@inproceedings{yang2023seq2seq,
  title     = {Seq2Seq Imitation Learning for Tactile Feedback-based Manipulation},
  author    = {Yang, Wenyan and Angleraud, Alexandre and Pieters, Roel S. and Pajarinen, Joni and
               K{\\"a}m{\\"a}r{\\"a}inen, Joni-Kristian},
  booktitle = {IEEE International Conference on Robotics and Automation (ICRA)},
  year      = {2023}
}""",
}

# What each policy type is, in one sentence (title, summary).
SUMMARIES: dict[str, tuple[str, str]] = {
    "seq2seq": (
        "Seq2Seq",
        "The paper's method: replay an expert exploration, encode the touches into a belief of the hidden "
        "object pose (Eq. 4), then decode the skill's via-points with a mixture-density head (Eq. 5-6).",
    ),
    "bc_lstm": (
        "BC-LSTM",
        "The paper's BC-LSTM baseline: an LSTM over the observation history predicting the next action.",
    ),
    "act_state": (
        "ACT (observation.state only)",
        "LeRobot's ACT trained on observation.state only (the Table I baseline): it sees what Seq2Seq sees "
        "at run time, never the hidden-state label.",
    ),
    "diffusion_state": (
        "Diffusion Policy (observation.state only)",
        "LeRobot's Diffusion Policy trained on observation.state only (the Table I baseline), with a history "
        "of n_obs_steps frames.",
    ),
}


def _plain(value: Any) -> Any:
    """A YAML-safe copy of a config value (tuples -> lists, enums -> their value, paths -> str)."""
    if isinstance(value, Enum):
        return _plain(value.value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def _known(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    """The entries of `data` that are fields of dataclass `cls` (a card written by a later version may have
    more)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in data.items() if k in names}


def _get(source: Any, key: str) -> Any:
    """`source[key]` for a dict (train_config.json), `source.key` for a config object; None when absent."""
    if source is None:
        return None
    return source.get(key) if isinstance(source, dict) else getattr(source, key, None)


# ── the facts ───────────────────────────────────────────────────────────────────────────────────────────


@dataclass
class DatasetFacts:
    """The training dataset, from its LeRobot metadata (and our sidecar, for a recorded sim dataset)."""

    repo_id: str
    root: str | None = None
    episodes: int | None = None  # None: not known (a card written from a train_config.json only)
    frames: int | None = None
    fps: int | None = None
    tasks: list[str] = field(default_factory=list)
    sim_task: str | None = None  # the sim_envs task it was recorded from (meta/seq2seq_info.json "env")
    randomize: str | None = None  # the randomization level it was recorded under

    @classmethod
    def from_meta(cls, meta: Any) -> DatasetFacts:
        """From a `LeRobotDatasetMetadata` (repo_id, root, total_episodes, total_frames, fps, tasks)."""
        root = getattr(meta, "root", None)
        info: dict[str, Any] = {}
        if root is not None and (Path(root) / schema.DATASET_SIDECAR).is_file():
            info = json.loads((Path(root) / schema.DATASET_SIDECAR).read_text())
        tasks = getattr(meta, "tasks", None)
        return cls(
            repo_id=str(meta.repo_id),
            root=None if root is None else str(root),
            episodes=int(meta.total_episodes),
            frames=int(meta.total_frames),
            fps=int(meta.fps),
            tasks=[] if tasks is None else [str(t) for t in tasks.index],
            sim_task=info.get("env"),
            randomize=info.get("randomize", "off" if info.get("env") else None),
        )


@dataclass
class TrainingFacts:
    """lerobot-train's settings, from its `TrainPipelineConfig` or the `train_config.json` it writes."""

    steps: int | None = None
    batch_size: int | None = None
    seed: int | None = None
    optimizer: str | None = None
    lr: float | None = None
    dataset_episodes: list[int] | None = None  # --dataset.episodes (None: all of them)
    eval_split: float | None = None  # --dataset.eval_split

    @classmethod
    def from_train_config(cls, cfg: Any) -> TrainingFacts:
        """From a TrainPipelineConfig, or the dict of its train_config.json."""
        optimizer, dataset = _get(cfg, "optimizer"), _get(cfg, "dataset")
        opt_type = _get(optimizer, "type")
        episodes = _get(dataset, "episodes")
        return cls(
            steps=_get(cfg, "steps"),
            batch_size=_get(cfg, "batch_size"),
            seed=_get(cfg, "seed"),
            optimizer=None if opt_type is None else str(opt_type),
            lr=_get(optimizer, "lr"),
            dataset_episodes=None if episodes is None else [int(e) for e in episodes],
            eval_split=_get(dataset, "eval_split"),
        )

    @classmethod
    def from_folder(cls, folder: str | Path) -> TrainingFacts | None:
        """From `folder/train_config.json`; None when there is none."""
        path = Path(folder) / TRAIN_CONFIG_FILE
        return cls.from_train_config(json.loads(path.read_text())) if path.is_file() else None


@dataclass
class Evaluation:
    """One seq2seq-eval result, and the settings that make it (`settings`: one result per setting)."""

    env: str
    episodes: int
    seed: int
    first_seed: int
    last_seed: int
    successes: int
    success_rate: float
    ci95_low: float
    ci95_high: float
    summary: str  # e.g. "success 176/200 = 88.0% [95% CI 82.8, 91.9]" (Wilson interval)
    randomize: str = "off"
    zero_wrench: bool = False
    hidden_state: list[float] | None = None
    date: str | None = None
    # run-time settings of the policy config it was evaluated with (seq2seq-eval --policy.set); None: none
    policy_settings: dict[str, Any] | None = None

    def settings(self) -> tuple[Any, ...]:
        """What identifies the evaluation: re-evaluating the same settings replaces its result."""
        pose = None if self.hidden_state is None else tuple(float(v) for v in self.hidden_state)
        policy = json.dumps(self.policy_settings or {}, sort_keys=True)
        return (self.env, self.episodes, self.seed, self.randomize, self.zero_wrench, pose, policy)

    @classmethod
    def from_eval_output(cls, out: dict[str, Any]) -> Evaluation:
        """From the dict `seq2seq-eval`'s `evaluate` returns (config, seeds, summary, created)."""
        cfg, s = out["config"], out["summary"]
        pose = cfg.get("hidden_state")
        return cls(
            env=str(cfg["env"]),
            episodes=int(s["n_episodes"]),
            seed=int(cfg["seed"]),
            first_seed=int(out["seeds"]["first"]),
            last_seed=int(out["seeds"]["last"]),
            successes=int(s["successes"]),
            success_rate=float(s["success_rate"]),
            ci95_low=float(s["ci95_low"]),
            ci95_high=float(s["ci95_high"]),
            summary=str(s["summary"]),
            randomize=str(cfg.get("randomize") or "off"),
            zero_wrench=bool(cfg.get("zero_wrench", False)),
            hidden_state=None if pose is None else [float(v) for v in pose],
            date=out.get("created"),
            policy_settings=dict(cfg["policy_overrides"]) if cfg.get("policy_overrides") else None,
        )


@dataclass
class CardFacts:
    """Everything a card says, kept in its metadata so that the card can be rewritten from it."""

    policy_type: str
    config: dict[str, Any] = field(default_factory=dict)  # the type's key settings (card_fields)
    inputs: dict[str, list[int]] = field(default_factory=dict)
    outputs: dict[str, list[int]] = field(default_factory=dict)
    n_parameters: int | None = None
    dataset: DatasetFacts | None = None
    training: TrainingFacts | None = None
    initialized_from: str | None = None  # the checkpoint it was loaded from before training on `dataset`
    # chosen by its held-out plan error (lerobot_seq2seq.selection: Selection.card_summary)
    selection: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = _plain(dataclasses.asdict(self))
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CardFacts:
        data = _known(cls, dict(data))
        if data.get("dataset") is not None:
            data["dataset"] = DatasetFacts(**_known(DatasetFacts, data["dataset"]))
        if data.get("training") is not None:
            data["training"] = TrainingFacts(**_known(TrainingFacts, data["training"]))
        return cls(**data)


# ── rendering ───────────────────────────────────────────────────────────────────────────────────────────


def evaluation_section(evaluations: list[Evaluation]) -> str:
    """The marker-delimited body of the card's Evaluation section: one row per evaluation setting."""
    if not evaluations:
        body = (
            "_Not evaluated yet: `seq2seq-eval --policy.path <this folder>` adds its result here "
            "(success over seeded held-out episodes, with a 95% Wilson interval)._"
        )
    else:
        rows = [
            "| task | episodes | seeds | success [95% Wilson CI] | randomization | wrench input | pose "
            "| date |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for e in evaluations:
            pose = "drawn per seed" if e.hidden_state is None else "fixed " + str(e.hidden_state)
            run_time = "".join(f"; policy {k}={v}" for k, v in sorted((e.policy_settings or {}).items()))
            rows.append(
                f"| `{e.env}` | {e.episodes} | {e.first_seed}-{e.last_seed} | "
                f"{e.summary.removeprefix('success ')} | {e.randomize}{run_time} | "
                f"{'zeroed (touch ablation)' if e.zero_wrench else 'as sensed'} | {pose} | {e.date or '-'} |"
            )
        body = "\n".join(
            [
                *rows,
                "",
                f"Episode j of `seq2seq-eval --seed s` uses seed {schema.EVAL_SEED_BASE:,} + s + j, held out "
                "from the recordings' seeds; each row is one run, replaced when the same settings are "
                "evaluated again.",
            ]
        )
    return f"{EVAL_BEGIN}\n{body}\n{EVAL_END}"


def splice_evaluations(text: str, evaluations: list[Evaluation]) -> str:
    """`text` with its marker-delimited evaluation section replaced (added at the end when it has none)."""
    section = evaluation_section(evaluations)
    start, end = text.find(EVAL_BEGIN), text.find(EVAL_END)
    if start >= 0 and end > start:
        return text[:start] + section + text[end + len(EVAL_END) :]
    return text.rstrip("\n") + "\n\n## Evaluation (seq2seq-eval)\n\n" + section + "\n"


def _template() -> str:
    return files("lerobot_seq2seq").joinpath("templates/model_card.md").read_text(encoding="utf-8")


def render_card(
    facts: CardFacts,
    evaluations: list[Evaluation] | None = None,
    license: str | None = None,
    tags: list[str] | None = None,
) -> ModelCard:
    """The card of `facts` (and `evaluations`) from templates/model_card.md; not validated (offline)."""
    evaluations = list(evaluations or [])
    dataset = facts.dataset
    tasks = list(dataset.tasks) if dataset is not None else []
    ours: dict[str, Any] = {
        FACTS_KEY: facts.to_dict(),
        EVALUATIONS_KEY: [_plain(dataclasses.asdict(e)) for e in evaluations],
    }
    data = ModelCardData(
        license=license or LICENSE,
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(set(tags or []).union(TAGS, {facts.policy_type})),
        model_name=facts.policy_type,
        datasets=None if dataset is None else [dataset.repo_id],
        **ours,
    )
    title, summary = SUMMARIES.get(facts.policy_type, (facts.policy_type, "A policy of the plugin."))
    if facts.policy_type == "seq2seq":  # the paper's variant names (Table I)
        if facts.config.get("oracle_weight"):
            title = "Seq2Seq-Oracle"
        elif facts.config.get("backbone") == "lstm":
            title = "Seq2Seq-LSTM"
    return ModelCard.from_template(
        data,
        template_str=_template(),
        title=title,
        summary=summary,
        paper=PAPER,
        policy_type=facts.policy_type,
        task=tasks[0] if tasks else None,
        other_tasks=tasks[1:],
        dataset=None if dataset is None else dataclasses.asdict(dataset),
        inputs={k: tuple(v) for k, v in facts.inputs.items()},
        outputs={k: tuple(v) for k, v in facts.outputs.items()},
        config=facts.config,
        n_parameters=facts.n_parameters,
        training=None if facts.training is None else dataclasses.asdict(facts.training),
        initialized_from=facts.initialized_from,
        selection=facts.selection,
        evaluation=evaluation_section(evaluations),
    )


def validate_when_online(card: ModelCard) -> None:
    """The Hub's metadata check (`ModelCard.validate`, as LeRobot's generate_model_card does); it needs the
    network, so it is skipped offline (HF_HUB_OFFLINE=1)."""
    if is_offline_mode():
        logger.info("offline: the model card's metadata is not validated against the Hub")
        return
    try:
        card.validate()
    except OfflineModeIsEnabled:
        logger.info("offline: the model card's metadata is not validated against the Hub")


# ── reading and writing cards ───────────────────────────────────────────────────────────────────────────


def save_card(card: ModelCard | str, folder: str | Path) -> Path:
    """Write `folder/README.md` atomically (a temporary file in the folder, then a rename)."""
    folder = Path(folder)
    path = folder / CARD_FILE
    fd, tmp = tempfile.mkstemp(prefix=f".{CARD_FILE}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:  # as ModelCard.save writes it
            f.write(str(card))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_card(folder: str | Path) -> ModelCard | None:
    path = Path(folder) / CARD_FILE
    return ModelCard.load(path) if path.is_file() else None


def card_facts(card: ModelCard | None) -> CardFacts | None:
    """The facts of one of our cards; None for no card or a card that is not ours."""
    facts = None if card is None else card.data.to_dict().get(FACTS_KEY)
    return CardFacts.from_dict(facts) if isinstance(facts, dict) else None


def card_evaluations(card: ModelCard | None) -> list[Evaluation]:
    rows = [] if card is None else card.data.to_dict().get(EVALUATIONS_KEY) or []
    return [Evaluation(**_known(Evaluation, r)) for r in rows if isinstance(r, dict)]


def upsert(evaluations: list[Evaluation], new: Evaluation) -> list[Evaluation]:
    """`evaluations` with `new` in place of the one of the same settings, else added at the end."""
    out = [e for e in evaluations if e.settings() != new.settings()]
    at = next((i for i, e in enumerate(evaluations) if e.settings() == new.settings()), len(out))
    return [*out[:at], new, *out[at:]]


def facts_of_checkpoint(folder: str | Path) -> CardFacts:
    """What a checkpoint folder says about itself without a card: its config.json and train_config.json."""
    folder = Path(folder)
    config = json.loads((folder / "config.json").read_text())
    train_file = folder / TRAIN_CONFIG_FILE
    train = json.loads(train_file.read_text()) if train_file.is_file() else {}
    ds = train.get("dataset") or {}
    shapes = {
        side: {k: list(v.get("shape", [])) for k, v in (config.get(f"{side}_features") or {}).items()}
        for side in ("input", "output")
    }
    return CardFacts(
        policy_type=str(config.get("type", "unknown")),
        inputs=shapes["input"],
        outputs=shapes["output"],
        dataset=DatasetFacts(repo_id=ds["repo_id"], root=ds.get("root")) if ds.get("repo_id") else None,
        training=TrainingFacts.from_train_config(train) if train else None,
    )


def record_selection(folder: str | Path, selection: dict[str, Any]) -> Path:
    """Record in the card of checkpoint `folder` that it was chosen by its held-out plan error
    (lerobot_seq2seq.selection), keeping its evaluations; a folder without our card gets ours."""
    folder = Path(folder)
    card = load_card(folder)
    facts = card_facts(card)
    if facts is None:
        facts = facts_of_checkpoint(folder)
    if facts.training is None:
        facts.training = TrainingFacts.from_folder(folder)
    facts.selection = dict(selection)
    data = {} if card is None else card.data.to_dict()
    return save_card(
        render_card(facts, card_evaluations(card), data.get("license"), data.get("tags")), folder
    )


def record_evaluation(folder: str | Path, evaluation: Evaluation) -> Path:
    """Add `evaluation` to the card of the checkpoint `folder` (replacing the result of the same settings),
    atomically. Our card is rewritten from its facts (the training settings filled in from
    train_config.json when it lacked them); another card keeps its text, with its evaluation section
    replaced or added; a folder without a card gets ours, from its config.json and train_config.json."""
    folder = Path(folder)
    card = load_card(folder)
    evaluations = upsert(card_evaluations(card), evaluation)
    facts = card_facts(card)
    if card is not None and facts is None:  # not ours: keep it, replace our section and metadata entry
        card.data = ModelCardData(
            **{**card.data.to_dict(), EVALUATIONS_KEY: [_plain(dataclasses.asdict(e)) for e in evaluations]}
        )
        card.text = splice_evaluations(card.text, evaluations)
        return save_card(card, folder)
    if facts is None:
        facts = facts_of_checkpoint(folder)
    if facts.training is None:
        facts.training = TrainingFacts.from_folder(folder)
    data = {} if card is None else card.data.to_dict()
    return save_card(render_card(facts, evaluations, data.get("license"), data.get("tags")), folder)


# ── the policies' side ──────────────────────────────────────────────────────────────────────────────────


class ModelCardMixin(_PolicyBase):
    """Our card for a LeRobot policy: `class XPolicy(ModelCardMixin, PreTrainedPolicy)`.

    The policy calls `remember_dataset(dataset_meta)` in `__init__`; `_save_pretrained` writes README.md
    after the config and weights (a policy with its own `_save_pretrained` calls `write_model_card`);
    `generate_model_card` (LeRobot's push) builds the same card with the training config and dataset
    LeRobot hands it. `card_fields` names the config settings the card shows.
    """

    card_fields: ClassVar[tuple[str, ...]] = ()
    card_dataset: DatasetFacts | None = None  # the dataset the policy was created from
    loaded_card: CardFacts | None = None  # the card of the checkpoint the policy was loaded from
    loaded_evaluations: list[Evaluation] | None = None
    loaded_from: str | None = None  # the path or repo id it was loaded from

    def remember_dataset(self, dataset_meta: Any) -> None:
        """Keep the dataset's facts (repo_id, root, episodes, frames, tasks) for the card."""
        self.card_dataset = None if dataset_meta is None else DatasetFacts.from_meta(dataset_meta)

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: Any, **kwargs: Any) -> Any:
        """LeRobot's load, keeping the checkpoint's card (a local folder's README.md) for later saves."""
        policy = super().from_pretrained(pretrained_name_or_path, **kwargs)
        folder = Path(str(pretrained_name_or_path))
        card = load_card(folder) if folder.is_dir() else None
        policy.loaded_card = card_facts(card) or (
            facts_of_checkpoint(folder) if (folder / "config.json").is_file() else None
        )
        policy.loaded_evaluations = card_evaluations(card)
        policy.loaded_from = str(pretrained_name_or_path)
        return policy

    def card_facts(
        self, config: Any = None, dataset: DatasetFacts | None = None, training: TrainingFacts | None = None
    ) -> CardFacts:
        """The facts of this policy (with `config`, e.g. a compacted copy, instead of self.config).

        Created from a dataset: that dataset, and `initialized_from` the checkpoint it was loaded from
        (if any). Loaded without a dataset: the loaded card's dataset, training settings and evaluations.
        """
        config = self.config if config is None else config
        loaded = self.loaded_card
        dataset = dataset or self.card_dataset
        trained_here = self.card_dataset is not None  # created from a dataset: a (new) training run
        if not trained_here and loaded is not None:
            dataset = dataset or loaded.dataset
            training = training or loaded.training
        features = {
            side: {k: list(ft.shape) for k, ft in (getattr(config, f"{side}_features", None) or {}).items()}
            for side in ("input", "output")
        }
        initialized_from = self.loaded_from if trained_here else None
        if not trained_here and loaded is not None:
            initialized_from = loaded.initialized_from
        return CardFacts(
            policy_type=str(config.type),
            config={k: _plain(getattr(config, k)) for k in self.card_fields if hasattr(config, k)},
            inputs=features["input"],
            outputs=features["output"],
            n_parameters=sum(p.numel() for p in self.parameters()),
            dataset=dataset,
            training=training,
            initialized_from=initialized_from,
        )

    def _card_evaluations(self) -> list[Evaluation]:
        """The loaded checkpoint's evaluations, while its weights are the ones evaluated (no new training)."""
        return [] if self.card_dataset is not None else list(self.loaded_evaluations or [])

    def write_model_card(self, save_directory: Path, config: Any = None) -> Path:
        """Write README.md into `save_directory` (training settings from a train_config.json there)."""
        facts = self.card_facts(config, training=TrainingFacts.from_folder(save_directory))
        return save_card(render_card(facts, self._card_evaluations()), save_directory)

    def _save_pretrained(self, save_directory: Path) -> None:
        # LeRobot 0.7 calls save_pretrained on every process of a distributed run (its own save writes on
        # the main process only): the card too.
        super()._save_pretrained(save_directory)
        if is_main_process():
            self.write_model_card(save_directory)

    def generate_model_card(
        self,
        dataset_repo_id: str,
        model_type: str,
        license: str | None,
        tags: list[str] | None,
        cfg: Any = None,
        dataset_meta: Any = None,
    ) -> ModelCard:
        """LeRobot's hook (push_model_to_hub): our card, with the run's training config and dataset."""
        dataset = None if dataset_meta is None else DatasetFacts.from_meta(dataset_meta)
        if dataset is None and self.card_dataset is None and dataset_repo_id:
            dataset = DatasetFacts(repo_id=dataset_repo_id)
        training = None if cfg is None else TrainingFacts.from_train_config(cfg)
        facts = self.card_facts(dataset=dataset, training=training)
        card = render_card(facts, self._card_evaluations(), license=license, tags=tags)
        validate_when_online(card)
        return card

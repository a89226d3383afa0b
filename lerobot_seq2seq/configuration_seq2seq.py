"""Configuration of the Seq2Seq policy (Yang et al., ICRA 2023, Section IV).

The policy reads whole episodes: every training sample is one (exploration, skill) pair. LeRobot hands it
single frames (no delta window: `observation_delta_indices` is None), and the policy finds each frame's
episode in the episode table it reads once from the training dataset (lerobot_seq2seq.episodes), by the
frame's `episode_index`. LeRobot's reader costs ~0.1 ms per frame, against ~4 ms per key for a whole-episode
window (docs/benchmarks.md), and the dataset needs no per-frame copy of its episode.
"""

from __future__ import annotations

import copy
from collections.abc import Collection
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from torch import Tensor

from dataset_tools import schema

BACKBONES = ("transformer", "lstm")
WRENCH_REFERENCES = ("absolute", "start")

# What a checkpoint saved before a field existed, or before its default changed, meant by it: a config.json
# without the key is read with this value, not with today's default (restore_legacy_defaults; the
# frozen-output fixtures of tests/fixtures are such checkpoints). The sensor-zero defaults changed in 0.2.0
# (docs/results.md, "Robustness": the absolute wrench lost up to 22 points to a 1.5 N sensor bias), the
# wrench-scale augmentation became a default in 0.3.0 (the controller-gains factor), and the exploration's
# geometry features in 0.4.0 (the snap-on's precision: docs/results.md, "Precision levers").
LEGACY_DEFAULTS: dict[str, Any] = {
    "wrench_reference": "absolute",
    "wrench_reference_frames": 1,
    "augment_wrench_noise": [0.0, 0.0],
    "augment_wrench_scale": 0.0,  # default 0.15 since 0.3.0
    "encoder_features": [],  # default ["pose_increment", "pose_from_start"] since 0.4.0
    "encoder_feature_floor": [1e-4, 1e-3],  # default [5e-4, 3e-3] since 0.4.0
}
# The defaults of each release that changed one, for the experiments that pin an older generation
# (lerobot_seq2seq/variants.py) and the tests: {release: {field: value}} over the fields of LEGACY_DEFAULTS.
RELEASE_DEFAULTS: dict[str, dict[str, Any]] = {
    "0.1.0": dict(LEGACY_DEFAULTS),
    "0.2.0": {
        **LEGACY_DEFAULTS,
        "wrench_reference": "start",
        "wrench_reference_frames": 5,
        "augment_wrench_noise": [0.3, 0.01],
    },
}
RELEASE_DEFAULTS["0.3.0"] = {**RELEASE_DEFAULTS["0.2.0"], "augment_wrench_scale": 0.15}
RELEASE_DEFAULTS["0.4.0"] = {
    **RELEASE_DEFAULTS["0.3.0"],
    "encoder_features": ["pose_increment", "pose_from_start"],
    "encoder_feature_floor": [5e-4, 3e-3],
}
PLAN_SAMPLING = ("mode", "sample")
# Encoder input features computed from the exploration's EE pose (Seq2SeqConfig.encoder_features).
ENCODER_FEATURES = ("pose_increment", "pose_from_start", "pose_from_contact")


def require(owner: str, ok: bool, field_name: str, value: object, allowed: str) -> None:
    """Raise a ValueError naming the config field, the value and what is allowed."""
    if not ok:
        raise ValueError(f"{owner}.{field_name}={value!r} is invalid: expected {allowed}.")


def _require(ok: bool, field_name: str, value: object, allowed: str) -> None:
    require("Seq2SeqConfig", ok, field_name, value, allowed)


def restore_legacy_defaults(cfg: Any, saved_keys: Collection[str]) -> list[str]:
    """Give the fields of LEGACY_DEFAULTS that a checkpoint's config.json lacks (`saved_keys`: its keys) the
    value they had when it was saved, unless the config holds something other than today's default (set
    on purpose, e.g. on the command line when fine-tuning). Returns the names restored."""
    defaults = {f.name: f for f in fields(cfg)}
    restored = []
    for name, legacy in LEGACY_DEFAULTS.items():
        if name in saved_keys or name not in defaults:
            continue
        f = defaults[name]
        default = f.default_factory() if f.default_factory is not MISSING else f.default
        if getattr(cfg, name) == default:
            setattr(cfg, name, copy.deepcopy(legacy))
            restored.append(name)
    return restored


def adamw_preset(cfg: Any) -> AdamWConfig:
    """The optimiser both seq2seq-family policies use (lr, weight decay and clipping from the config)."""
    return AdamWConfig(
        lr=cfg.optimizer_lr,
        weight_decay=cfg.optimizer_weight_decay,
        grad_clip_norm=cfg.optimizer_grad_clip_norm,
    )


def check_state_batch(obs: Tensor) -> None:
    """select_action's input: observation.state (B, 18)."""
    if obs.dim() != 2 or obs.shape[1] != schema.STATE_DIM:
        raise ValueError(f"observation.state has shape {tuple(obs.shape)}, expected (B, {schema.STATE_DIM}).")


def check_dataset_features(policy_name: str, available: set[str]) -> None:
    """Raise if a dataset lacks a feature the seq2seq family needs (names every missing key)."""
    missing = schema.missing_keys(available)
    if missing:
        raise ValueError(
            f"The dataset lacks the feature(s) {missing} that policy '{policy_name}' needs "
            f"(required: {list(schema.REQUIRED_KEYS)}; found: {sorted(available)}). "
            "Record with `seq2seq-dataset record` or convert with `seq2seq-dataset convert`; "
            "docs/dataset-format.md lists the format."
        )


def validate_state_action(
    input_features: dict[str, PolicyFeature] | None, output_features: dict[str, PolicyFeature] | None
) -> None:
    """Both seq2seq-family policies read the 18-D `observation.state` and write the 6-D `action`."""
    inputs, outputs = input_features or {}, output_features or {}
    for key, feats, dim, meaning in (
        (schema.OBS_STATE, inputs, schema.STATE_DIM, "wrench 6 + EE pose 6 + EE velocity 6"),
        (schema.ACTION, outputs, schema.ACTION_DIM, "EE target displacement"),
    ):
        if key not in feats:
            raise ValueError(
                f"The policy needs the feature '{key}' ({dim}-D, {meaning}) but got only {sorted(feats)}: "
                "check the dataset or env features (docs/dataset-format.md)."
            )
        if tuple(feats[key].shape) != (dim,):
            raise ValueError(
                f"Feature '{key}' has shape {tuple(feats[key].shape)}, expected ({dim},) = {meaning}."
            )


@PreTrainedConfig.register_subclass("seq2seq")
@dataclass
class Seq2SeqConfig(PreTrainedConfig):
    """Seq2Seq imitation learning: encode an exploration trajectory, decode skill via-points.

    Args:
        backbone: "transformer" (the paper's Seq2Seq) or "lstm" (the paper's Seq2Seq-LSTM).
        latent_dim: size of z_T, the encoder's belief of the hidden state (3 = x, y, yaw in the paper).
        max_exploration_steps: longest exploration T the model accepts (the episode table and the bank).
        max_skill_steps: longest skill trajectory M the decoder plans.
        dim_model, n_heads, n_encoder_layers, n_decoder_layers, dim_feedforward, dropout: backbone size.
            Defaults are sized for tens of demonstrations and a 2-core CPU (~0.4 M parameters).
        n_components: K, the number of Gaussians of the mixture-density head (Eq. 5).
        min_std: floor on the mixture's standard deviations, in standardised via-point units.
        oracle_weight: w of the supervised term w * ||z_T - e||^2 (Eq. 7, "Seq2Seq-Oracle"); 0 disables it.
            With latent_dim == 3 (the paper) z_T is the estimate of e; with a wider belief the term
            supervises a linear 3-D head of it, ||W z_T + b - e||^2 (`Seq2Seq.estimate`; a departure, an
            option: the belief may carry more than the pose, e.g. the contact track's shape).
        oracle_all_steps: supervise every online belief z_t of the exploration, not only z_T (the term
            becomes the mean of ||z_t - e||^2 over the valid exploration steps; a departure from Eq. 7, an
            option: it asks the estimate to be right as early as the touches allow, the paper's Fig. 8b).
            It needs `observation.hidden_state` in the dataset.
        wrench_reference: "start" (default) subtracts the exploration's start reading (the mean of its first
            `wrench_reference_frames`, taken before any touch) from every reading of the exploration, the
            way a real F/T sensor is re-zeroed before a task, so that a constant sensor bias cancels exactly
            (the encoder sees the wrench relative to its start; sim_envs.randomization "bias");
            "absolute" reads the wrench as the sensor gives it (the default before 0.2.0: a 1.5 N bias cost
            it up to 22 points on the door).
        wrench_reference_frames: k, the number of first exploration readings whose mean is the "start"
            reference (causal: step t < k uses the mean of readings 0..t). One reading (k = 1) turns that
            reading's white noise into an offset of the whole exploration (measured: -4 points under the
            `noise` factor on the door); the mean of k readings divides it by sqrt(k). They must be taken
            before the first touch: the earliest contact in the recorded demonstrations is at step 9
            (door) and 10 (snap-on), so k <= 5 leaves margin. With "absolute" it only sets the start
            reading the wrench-scale augmentation scales about (augment_wrench_scale).
        augment_wrench_bias, augment_wrench_noise: training-time augmentation of the exploration wrench,
            (force N, torque N m): a constant offset per sample drawn N(0, sigma) per axis, and white noise
            N(0, sigma) per step and axis, in physical units (converted with the wrench's standardisation
            scale, fixed at creation). [0, 0] disables each. Default: no bias augmentation (the start
            reference cancels a bias) and white noise of 0.3 N / 0.01 N m, the realistic sensor noise,
            applied before the reference, so that training sees the noise of the start reading as an offset
            and learns to ignore it (measured on the door, three seeds: with both defaults every sensor
            factor stays within 3 points of the expert; docs/results.md).
        augment_wrench_scale: sigma of a per-sample scale exp(N(0, sigma)) of the exploration wrench in
            training (before bias and noise), about the sample's start reading (the mean of its first
            `wrench_reference_frames`, before any touch: the contact forces are scaled, the sensor's
            free-space offset kept): another unit's contact stiffness, another controller gain (the
            randomization "gains" scales the impedance stiffness by U(0.8, 1.2), so the same exploration
            presses harder or softer). Default 0.15 (0.3.0; measured on the door, three seeds, the training
            config's 3,000 steps: every single factor within 1.5 points of the expert; docs/results.md,
            "Robustness"); 0 disables it. A side effect, measured: with it the policy also reads the
            contact from the probe's pose, so that on the door it keeps ~95% with the wrench withheld
            (without it ~4-12%; docs/results.md, "Touch ablation").
        augment_planar: the planar symmetry augmentation (issue 26, lever 3; lerobot_seq2seq/symmetry.py): in
            training each (exploration, skill) pair is shown under its own rigid transform of the whole scene,
            a shift (dx, dy) and a turn dyaw about the vertical through the episode's start, drawn uniformly
            within +-(max |dx| m, max |dy| m, max |dyaw| rad): poses, velocities, the world-frame wrench, the
            actions and the via-points move together, which is another valid demonstration as far as the
            physics goes (the replay test, tests/policy/test_symmetry.py, and its stated limits). Default
            [0, 0, 0], off. Not with oracle_weight > 0 (the policy does not keep the hidden-state label's
            standardisation, so it cannot move the label with the scene).
        augment_planar_up: the world's vertical (+z) in the task's reference tool frame, R_ref^T e_z: the
            axis the orientation coordinates turn about. Default (0, 0, -1), a tool pointing down, as in
            both simulated tasks.
        encoder_features: geometry features of the exploration appended to each encoder token (the policy's
            own preprocessing; the dataset keeps its 18-D observation), each standardised per exploration
            step with statistics fixed from the training data at creation (`Seq2Seq.feature_loc/scale`):
            "pose_increment" is the EE pose's change since the previous step, pose_t - pose_{t-1} (6);
            "pose_from_start" the EE pose relative to the exploration's first pose, pose_t - pose_0 (6);
            "pose_from_contact" the EE pose relative to its pose at the first touch, p_t - p_{t_c} from t_c on
            and 0 before (6; t_c: the first step whose force differs from the start reading by more than
            `contact_threshold`; an option, issue 26's "contact onset": the track's shape after the touch,
            the slide's slope, without where the touch was).
            Why: the rail's yaw is the slope of the contact track, ~0.17 mm of x per degree and slide step,
            0.005 of the pose's dataset-wide standard deviation (33 mm); standardised per step (over
            episodes at the same step of the replayed exploration) the same change is ~0.2 units per
            degree. A floor on each step's scale (`encoder_feature_floor`) keeps steps that never vary from
            magnifying nothing into noise. A departure from the paper (issue 26's "input geometry" lever).
            Default both (0.4.0; measured on the snap-on, 50 demonstrations, three seeds: 85.7% against
            38.3% for the paper's tokens, the door 99%+; docs/results.md, "Precision levers"); [] gives the
            paper's tokens (o_t, a_t), the default before 0.4.0.
        encoder_feature_floor: (position m, rotation rad), the smallest per-step scale of the geometry
            features. Steps whose motion is the same in every demonstration get this scale: a perturbation
            that changes the motion there (another controller gain, friction) moves the features by (its
            change / floor) units, so a larger floor trades precision in training's conditions for
            robustness to conditions it did not see. Default 0.5 mm, 3 mrad (0.4.0; the snap-on, three seeds:
            clean 85.7%, controller gains 71.3%, `realistic` told the latency 58.8%; with 0.1 mm, 1 mrad
            85.2%, 56.7%, 47.0%; with 2 mm, 10 mrad 68.0% clean on the seed where both made 88.5%;
            docs/results.md).
        contact_threshold: N, the force change from the start reading (the mean of the first
            `wrench_reference_frames` readings) that marks the first touch for "pose_from_contact"; the
            white noise of a real sensor (0.3 N) stays well below the default 2 N, the snap-on's and the
            door's first touches well above it. Used only with that feature.
        observation_latency_steps: L, the known latency of the robot's observations in control steps (a
            run-time setting, not used in training; take it from the sensing pipeline's data sheet or a
            measurement: a ROS pipeline feeding a 10 Hz loop is typically 1). The policy reads the
            exploration's observations L steps late, beside the actions that caused them, and holds still
            for L steps after its last exploration action before it plans, so that the encoder sees the
            sequence it was trained on (a departure from the paper, which assumes no latency). 0: none.
        homing: before it explores, the policy servoes the tool to the pose the chosen exploration of its
            bank started from (its episode's first EE pose, carried in the checkpoint) whenever the robot
            starts elsewhere, then waits for it to settle, so that the exploration's touches and the skill's
            via-points (relative to the start) happen where the demonstration's did: a robot starts where
            its last motion left it (sim_envs.randomization "start"). A run-time setting; a departure from
            the paper, whose robot starts at home. No-op when the robot already starts there (within
            `homing_tolerance`, at rest: zero steps, the episode is the same), and for checkpoints written
            before the bank carried its start poses.
        homing_tolerance: (position m, rotation rad): arrived when the EE pose is this close to the start
            pose and moving slower than `homing_speed_tolerance` (m/s, rad/s).
        max_homing_steps: the policy explores after this many control steps of homing even if it has not
            arrived (the episode's step limit counts homing steps too).
        length_weight: weight of the skill-length classifier's loss (a departure from the paper, which
            does not say how M is chosen: a small head predicts M from z_T).
        decoder_input_noise: std of the Gaussian noise added to the decoder's previous-via-point inputs
            during training, in standardised via-point units (a departure from the paper: with teacher
            forcing alone the planner learns to copy p_{t-1} and its own errors then accumulate over the
            M steps of an open-loop plan; the noise teaches it to correct them). 0 disables it.
        plan_sampling: "mode" plans with the mean of the most likely component at each step (default,
            like robomimic's low-noise evaluation); "sample" draws from the mixture.
        max_action_step: per-step bound (m for xyz, rad for the rotation) the policy clips its emitted
            skill actions to. Must not exceed the env's action bound, so that the policy's integrated
            target pose stays equal to the controller's.
        exploration_bank_size: number of expert exploration trajectories carried in the checkpoint. 0 means
            "fill it from the training dataset when the policy is created": the checkpoint then carries the
            explorations of the episodes that reached `forward` in training (with --dataset.episodes or an
            eval split, only those), or all of the dataset's if none has yet.
        bank_seed: seed of the generator that picks an exploration trajectory for each env on reset().
        episode_context, anchor_frames: deprecated, only the defaults (true, 0) are accepted, so that older
            checkpoints load; they chose between the per-frame episode copy and whole-episode windows, both
            replaced by the episode table. They will be removed.
    """

    backbone: str = "transformer"
    latent_dim: int = 3
    max_exploration_steps: int = 30
    max_skill_steps: int = 50

    dim_model: int = 128
    n_heads: int = 4
    n_encoder_layers: int = 2
    n_decoder_layers: int = 2
    dim_feedforward: int = 256
    dropout: float = 0.1

    n_components: int = 5
    min_std: float = 0.05
    oracle_weight: float = 0.0
    oracle_all_steps: bool = False
    wrench_reference: str = "start"
    wrench_reference_frames: int = 5
    augment_wrench_bias: list[float] = field(default_factory=lambda: [0.0, 0.0])
    augment_wrench_noise: list[float] = field(default_factory=lambda: [0.3, 0.01])
    augment_wrench_scale: float = 0.15
    augment_planar: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    augment_planar_up: list[float] = field(default_factory=lambda: [0.0, 0.0, -1.0])
    encoder_features: list[str] = field(default_factory=lambda: ["pose_increment", "pose_from_start"])
    encoder_feature_floor: list[float] = field(default_factory=lambda: [5e-4, 3e-3])
    contact_threshold: float = 2.0
    observation_latency_steps: int = 0
    homing: bool = True
    homing_tolerance: list[float] = field(default_factory=lambda: [0.0005, 0.005])
    homing_speed_tolerance: list[float] = field(default_factory=lambda: [0.005, 0.05])
    max_homing_steps: int = 20
    length_weight: float = 1.0

    decoder_input_noise: float = 0.1
    plan_sampling: str = "mode"
    max_action_step: list[float] = field(default_factory=lambda: [0.02, 0.02, 0.02, 0.05, 0.05, 0.05])
    exploration_bank_size: int = 0
    bank_seed: int = 0
    episode_context: bool = True
    anchor_frames: int = 0

    # Observations are standardised by the processor. Actions are not: the model integrates them into
    # target poses (via-points), which only works on physical displacements (see modeling_seq2seq).
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    optimizer_lr: float = 1e-3
    optimizer_weight_decay: float = 1e-4
    optimizer_grad_clip_norm: float = 1.0
    scheduler_warmup_steps: int = 200
    scheduler_decay_steps: int = 5000

    def __post_init__(self) -> None:
        super().__post_init__()
        _require(self.backbone in BACKBONES, "backbone", self.backbone, f"one of {BACKBONES}")
        _require(
            self.plan_sampling in PLAN_SAMPLING,
            "plan_sampling",
            self.plan_sampling,
            f"one of {PLAN_SAMPLING}",
        )
        for name in ("latent_dim", "max_exploration_steps", "max_skill_steps", "dim_model", "n_heads",
                     "n_encoder_layers", "n_decoder_layers", "dim_feedforward", "n_components"):  # fmt: skip
            value = getattr(self, name)
            _require(isinstance(value, int) and value >= 1, name, value, "an integer >= 1")
        _require(
            self.dim_model % self.n_heads == 0,
            "dim_model",
            self.dim_model,
            f"a multiple of n_heads={self.n_heads}",
        )
        _require(0.0 <= self.dropout < 1.0, "dropout", self.dropout, "a float in [0, 1)")
        _require(self.min_std > 0.0, "min_std", self.min_std, "a float > 0")
        _require(self.oracle_weight >= 0.0, "oracle_weight", self.oracle_weight, "a float >= 0")
        _require(
            self.wrench_reference in WRENCH_REFERENCES,
            "wrench_reference",
            self.wrench_reference,
            f"one of {WRENCH_REFERENCES}",
        )
        _require(
            isinstance(self.wrench_reference_frames, int) and self.wrench_reference_frames >= 1,
            "wrench_reference_frames",
            self.wrench_reference_frames,
            "an integer >= 1 (an exploration shorter than it is referenced to the mean of all its readings)",
        )
        _require(
            isinstance(self.augment_wrench_scale, (int, float)) and 0.0 <= self.augment_wrench_scale <= 1.0,
            "augment_wrench_scale",
            self.augment_wrench_scale,
            "a float in [0, 1]",
        )
        _require(
            len(self.augment_planar) == 3
            and all(0.0 <= float(v) < float("inf") for v in self.augment_planar),
            "augment_planar",
            self.augment_planar,
            "three finite floats >= 0: (max |dx| m, max |dy| m, max |dyaw| rad)",
        )
        up_norm = sum(float(v) ** 2 for v in self.augment_planar_up) ** 0.5
        _require(
            len(self.augment_planar_up) == 3 and abs(up_norm - 1.0) < 1e-6,
            "augment_planar_up",
            self.augment_planar_up,
            "a unit 3-vector: the world's +z in the reference tool frame (0, 0, -1 for a tool pointing down)",
        )
        _require(
            self.oracle_weight == 0.0 or not any(self.augment_planar),
            "augment_planar",
            self.augment_planar,
            "[0, 0, 0] when oracle_weight > 0 (the hidden-state label cannot be moved with the scene: its "
            "standardisation is not kept by the policy); use it with plain Seq2Seq",
        )
        for name in ("augment_wrench_bias", "augment_wrench_noise"):
            value = getattr(self, name)
            _require(
                len(value) == 2 and all(float(v) >= 0 for v in value),
                name,
                value,
                "two floats >= 0: (force N, torque N m)",
            )
        _require(
            all(name in ENCODER_FEATURES for name in self.encoder_features)
            and len(set(self.encoder_features)) == len(self.encoder_features),
            "encoder_features",
            self.encoder_features,
            f"a list of distinct names among {ENCODER_FEATURES} (or [])",
        )
        _require(
            len(self.encoder_feature_floor) == 2 and all(float(v) > 0 for v in self.encoder_feature_floor),
            "encoder_feature_floor",
            self.encoder_feature_floor,
            "two floats > 0: (position m, rotation rad)",
        )
        _require(self.contact_threshold > 0, "contact_threshold", self.contact_threshold, "a force > 0 (N)")
        _require(
            isinstance(self.observation_latency_steps, int) and 0 <= self.observation_latency_steps <= 10,
            "observation_latency_steps",
            self.observation_latency_steps,
            "an integer in [0, 10] (control steps)",
        )
        for name in ("homing_tolerance", "homing_speed_tolerance"):
            value = getattr(self, name)
            _require(
                len(value) == 2 and all(float(v) > 0 for v in value),
                name,
                value,
                "two floats > 0: (position, rotation)",
            )
        _require(
            isinstance(self.max_homing_steps, int) and 0 <= self.max_homing_steps <= 100,
            "max_homing_steps",
            self.max_homing_steps,
            "an integer in [0, 100] (control steps)",
        )
        _require(
            not self.oracle_all_steps or self.oracle_weight > 0,
            "oracle_all_steps",
            self.oracle_all_steps,
            "false unless oracle_weight > 0 (it changes the oracle term, which is off)",
        )
        _require(
            self.decoder_input_noise >= 0.0, "decoder_input_noise", self.decoder_input_noise, "a float >= 0"
        )
        _require(self.length_weight >= 0.0, "length_weight", self.length_weight, "a float >= 0")
        _require(
            self.oracle_weight == 0.0 or self.latent_dim >= schema.HIDDEN_DIM,
            "latent_dim",
            self.latent_dim,
            f">= {schema.HIDDEN_DIM} (the hidden-state size) when oracle_weight > 0",
        )
        _require(
            len(self.max_action_step) == schema.ACTION_DIM and all(v > 0 for v in self.max_action_step),
            "max_action_step",
            self.max_action_step,
            f"{schema.ACTION_DIM} positive floats",
        )
        removed = (
            "the window data path was removed: the policy reads whole episodes from its episode table, "
            "datasets need no observation.context; drop the flag"
        )
        _require(self.episode_context is True, "episode_context", self.episode_context, f"true ({removed})")
        _require(self.anchor_frames == 0, "anchor_frames", self.anchor_frames, f"0 ({removed})")
        _require(
            self.exploration_bank_size >= 0,
            "exploration_bank_size",
            self.exploration_bank_size,
            "an int >= 0",
        )

    @property
    def observation_delta_indices(self) -> None:
        """None: one frame per sample, its episode comes from the episode table."""
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return adamw_preset(self)

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            peak_lr=self.optimizer_lr,
            decay_lr=self.optimizer_lr * 0.05,
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
        )

    def validate_features(self) -> None:
        """Check the state/action shapes and keep labels out of the model inputs and of normalisation."""
        validate_state_action(self.input_features, self.output_features)
        # The phase marker and the hidden-state label are not inputs: the phase is only used to split
        # episodes, and e is a training target (Eq. 7) that the policy never sees at inference. The legacy
        # observation.context of older datasets is read by nobody.
        for key in (schema.PHASE, schema.HIDDEN_STATE, schema.CONTEXT):
            self.input_features.pop(key, None)

    def validate_dataset_features(self, available: set[str]) -> None:
        """Check a training dataset's feature names (called when the policy is built from a dataset)."""
        check_dataset_features("seq2seq", available)
        if self.oracle_weight > 0 and schema.HIDDEN_STATE not in available:
            raise ValueError(
                f"Seq2SeqConfig.oracle_weight={self.oracle_weight} needs the label '{schema.HIDDEN_STATE}' "
                "in the dataset, which it lacks: record it with the sim experts or set oracle_weight=0."
            )

    @property
    def normalized_label_features(self) -> dict[str, PolicyFeature]:
        """Labels the processor standardises although they are no model input (the oracle target e)."""
        return {schema.HIDDEN_STATE: PolicyFeature(type=FeatureType.STATE, shape=(schema.HIDDEN_DIM,))}

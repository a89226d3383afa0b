"""Configuration of the BC-LSTM baseline (the paper's Table I): an LSTM over the observation history."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode
from lerobot.optim.optimizers import AdamWConfig

from dataset_tools import schema

from .configuration_seq2seq import adamw_preset, check_dataset_features, require, validate_state_action


def _require(ok: bool, field_name: str, value: object, allowed: str) -> None:
    require("BCLSTMConfig", ok, field_name, value, allowed)


@PreTrainedConfig.register_subclass("bc_lstm")
@dataclass
class BCLSTMConfig(PreTrainedConfig):
    """Behaviour cloning with an LSTM: a_t = f(o_1 .. o_t), trained with a mean-squared error.

    Args:
        history: number of past frames (including the current one) a training window holds; set it to
            the longest episode so the LSTM sees the whole exploration, as at inference, where the
            recurrent state runs from reset() on.
        dim_model, n_layers, dropout: LSTM size.
    """

    history: int = 80
    dim_model: int = 128
    n_layers: int = 2
    dropout: float = 0.1

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {"STATE": NormalizationMode.MEAN_STD, "ACTION": NormalizationMode.MEAN_STD}
    )
    optimizer_lr: float = 1e-3
    optimizer_weight_decay: float = 1e-4
    optimizer_grad_clip_norm: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("history", "dim_model", "n_layers"):
            value = getattr(self, name)
            _require(isinstance(value, int) and value >= 1, name, value, "an integer >= 1")
        _require(0.0 <= self.dropout < 1.0, "dropout", self.dropout, "a float in [0, 1)")

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(-(self.history - 1), 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return [0]

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return adamw_preset(self)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        validate_state_action(self.input_features, self.output_features)
        # Labels, not inputs: BC sees o_t only. The legacy observation.context of older datasets is no input
        # either (LeRobot still reads it into every window: see validate_dataset_features).
        for key in (schema.PHASE, schema.HIDDEN_STATE, schema.CONTEXT):
            self.input_features.pop(key, None)

    def validate_dataset_features(self, available: set[str]) -> None:
        check_dataset_features("bc_lstm", available)
        if schema.CONTEXT in available:
            logging.getLogger(__name__).warning(
                "The dataset has the legacy column %s: LeRobot reads it into every %d-frame training window "
                "(unused by BC-LSTM, and ~100x the data of the window's other keys). Train on a copy without "
                "it: `seq2seq-dataset strip-context SRC --root DST`.",
                schema.CONTEXT,
                self.history,
            )

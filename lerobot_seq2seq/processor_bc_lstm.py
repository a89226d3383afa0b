"""Pre/post-processing of the BC-LSTM baseline: LeRobot's default pipeline (MEAN_STD state and action)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_bc_lstm import BCLSTMConfig


def make_bc_lstm_pre_post_processors(
    config: BCLSTMConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats)

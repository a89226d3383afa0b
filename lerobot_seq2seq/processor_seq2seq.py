"""Pre/post-processing pipelines of the Seq2Seq policy (normalisation lives here, never in the model)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.processor.normalize_processor import NormalizerProcessorStep

from dataset_tools import schema

from .configuration_seq2seq import Seq2SeqConfig


def context_stats(state_stats: dict[str, Any], context_frames: int) -> dict[str, np.ndarray]:
    """MEAN_STD statistics for observation.context that standardise each row's state part exactly like
    observation.state and leave the action, phase and valid channels as they are (mean 0, std 1)."""
    mean = np.zeros((context_frames, schema.CONTEXT_CHANNELS), dtype=np.float32)  # (L, C)
    std = np.ones((context_frames, schema.CONTEXT_CHANNELS), dtype=np.float32)
    mean[:, schema.CONTEXT_STATE] = np.asarray(state_stats["mean"], dtype=np.float32).reshape(-1)
    std[:, schema.CONTEXT_STATE] = np.asarray(state_stats["std"], dtype=np.float32).reshape(-1)
    return {"mean": mean.reshape(-1), "std": std.reshape(-1)}


def make_seq2seq_pre_post_processors(
    config: Seq2SeqConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Rename -> batch -> device -> normalise; unnormalise -> cpu.

    observation.state is standardised (MEAN_STD); actions pass through unchanged (IDENTITY, the model
    integrates them into target poses); the hidden-state label, which is no model input, is standardised
    too so that Eq. 7's ||z_T - e||^2 weighs x, y and yaw alike. The phase marker is left as it is. The
    episode context (training only) gets its state channels standardised with observation.state's
    statistics (`context_stats`, replacing the per-element ones LeRobot computed for that column), so that
    training sees the same numbers as the window path and as `select_action` at run time.
    """
    steps = make_default_policy_processor_steps(config, dataset_stats)
    features = {**config.input_features, **config.normalized_label_features, **config.output_features}
    stats: dict[str, dict[str, Any]] | None = dataset_stats  # LeRobot hands numpy arrays here
    if dataset_stats is not None and schema.CONTEXT in dataset_stats and schema.OBS_STATE in dataset_stats:
        shape = tuple(np.asarray(dataset_stats[schema.CONTEXT]["mean"]).shape)
        L = schema.context_frames_of(shape)
        stats = {**dataset_stats, schema.CONTEXT: context_stats(dataset_stats[schema.OBS_STATE], L)}
        features[schema.CONTEXT] = PolicyFeature(type=FeatureType.STATE, shape=shape)
    normalize = NormalizerProcessorStep(
        features=features,
        norm_map=config.normalization_mapping,
        stats=stats,
    )
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, normalize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )

"""Pre/post-processing pipelines of the Seq2Seq policy (normalisation lives here, never in the model)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.processor.normalize_processor import NormalizerProcessorStep

from .configuration_seq2seq import Seq2SeqConfig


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
    too so that Eq. 7's ||z_T - e||^2 weighs x, y and yaw alike. The phase marker is left as it is.
    """
    steps = make_default_policy_processor_steps(config, dataset_stats)
    normalize = NormalizerProcessorStep(
        features={**config.input_features, **config.normalized_label_features, **config.output_features},
        norm_map=config.normalization_mapping,
        stats=dataset_stats,
    )
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, normalize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )

"""Dataset tools for lerobot-seq2seq: record, convert, validate, inspect, subset and share LeRobot v3
datasets with an exploration/skill split. The frame is defined once in `dataset_tools.schema`."""

from dataset_tools.episode import Episode
from dataset_tools.errors import DatasetInputError, Problem

__all__ = ["DatasetInputError", "Episode", "Problem"]

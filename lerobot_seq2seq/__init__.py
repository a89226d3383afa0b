"""lerobot-seq2seq: Seq2Seq imitation learning for tactile feedback-based manipulation, as LeRobot policies.

LeRobot registers our policy types by importing `lerobot_policy_seq2seq` (its plugin discovery), which
imports the configuration modules. This package itself imports nothing heavy, so that every command's
`--help` answers at once: `Seq2SeqConfig` and `BCLSTMConfig` are imported (and so registered) on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .configuration_bc_lstm import BCLSTMConfig
    from .configuration_seq2seq import Seq2SeqConfig

_LAZY = {"BCLSTMConfig": ".configuration_bc_lstm", "Seq2SeqConfig": ".configuration_seq2seq"}

__all__ = ["BCLSTMConfig", "Seq2SeqConfig"]


def __getattr__(name: str) -> Any:
    # PEP 562: the configs import lerobot and torch (~5 s), which a command's --help must not wait for
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

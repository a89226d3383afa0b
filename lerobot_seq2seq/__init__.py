"""lerobot-seq2seq: Seq2Seq imitation learning for tactile feedback-based manipulation, as LeRobot policies.

Importing this package registers the policy types `seq2seq` and `bc_lstm` with LeRobot.
"""

from .configuration_bc_lstm import BCLSTMConfig
from .configuration_seq2seq import Seq2SeqConfig

__all__ = ["BCLSTMConfig", "Seq2SeqConfig"]

"""Command-line entry points: `seq2seq-eval` (eval.py) and the replay tool (replay.py)."""

"""Experiments: the steps (runs), declarative specs and their runner and report (seq2seq-exp)."""

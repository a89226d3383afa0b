"""Command-line entry points, each a thin front-end over the library (harness/, viz/, exp/): seq2seq-eval,
-replay, -demo, -dagger, -select, -exp and -serve-config."""

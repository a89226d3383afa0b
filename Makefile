# lerobot-seq2seq: the two set-up commands of the README are `make demo` and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
export HF_HUB_OFFLINE ?= 1
export MUJOCO_GL ?= egl

.PHONY: setup demo test test-fast lint format bench

setup:
	@bash tools/setup_venv.sh

## The main job on the embedded default (door-open, simulated): record, train, evaluate.
demo: setup
	$(PY) -m lerobot_seq2seq.scripts.demo

## The whole test suite (offline, CPU); the 20 slowest tests are listed at the end, so that regressions show.
test: setup
	$(PY) -m pytest -q --durations=20

## The unit tests only (no training, no recording, no subprocess: tests marked `slow` are left out).
test-fast: setup
	$(PY) -m pytest -q -m "not slow" --durations=10

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy lerobot_seq2seq lerobot_policy_seq2seq lerobot_robot_franka_seq2seq dataset_tools sim_envs

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: setup
	$(PY) bench/bench_policy.py
	$(PY) bench/bench_env.py
	$(PY) bench/bench_dataset.py

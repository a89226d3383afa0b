# lerobot-seq2seq: the two set-up commands of the README are `make demo` and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
export HF_HUB_OFFLINE ?= 1
export MUJOCO_GL ?= egl

.PHONY: setup demo test lint format bench

setup:
	@bash tools/setup_venv.sh

## The main job on the embedded default (door-open, simulated): record, train, evaluate.
demo: setup
	$(PY) -m lerobot_seq2seq.scripts.demo

## The test suite (offline, CPU).
test: setup
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy lerobot_seq2seq lerobot_policy_seq2seq dataset_tools sim_envs

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: setup
	$(PY) bench/bench_policy.py
	$(PY) bench/bench_env.py
	$(PY) bench/bench_dataset.py

"""Settings of the whole test session: this file is imported before any test module (and so before
`datasets`, which reads its cache folder from the environment when it is imported)."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

# LeRobot loads a dataset through datasets.Dataset.from_parquet, which writes an Arrow copy of each parquet
# file into HF_DATASETS_CACHE (~/.cache/huggingface/datasets by default) and never removes it. The suite
# loads its small datasets from temporary folders (166 Arrow files, 19 MB a run, measured); in the user's
# cache they would outlive those folders, run after run. They go to a folder of the session's own instead,
# removed when the session ends (subprocesses such as lerobot-train inherit the variable).
if "datasets" in sys.modules:  # too late: the cache folder was read already
    raise RuntimeError("tests/conftest.py: `datasets` was imported before the test session set its cache")
SESSION_DATASETS_CACHE = Path(tempfile.mkdtemp(prefix="seq2seq-tests-hf-datasets-"))
os.environ["HF_DATASETS_CACHE"] = str(SESSION_DATASETS_CACHE)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    shutil.rmtree(SESSION_DATASETS_CACHE, ignore_errors=True)


# ---- the two tiers --------------------------------------------------------------------------------
# `make test` runs everything; `make test-fast` (`-m "not slow"`) the unit tests only. A test is `slow` when
# it is marked so (it trains, records, or starts a subprocess such as lerobot-train), or when it uses one of
# these fixtures, whose set-up trains a policy or records demonstrations once per module: a fast test that
# used one would pay for it whenever the slow tests before it are deselected.
TRAINING_FIXTURES: frozenset[str] = frozenset(
    {
        "checkpoint",  # tests/policy/test_model_card.py: lerobot-train on a recorded door dataset
        "door_root",  # tests/policy/test_model_card.py: records door demonstrations
        "door_roots",  # tests/scripts/test_replay.py: records door demonstrations
        "expert_records",  # tests/scripts/test_eval.py: expert episodes
        "policies",  # tests/scripts/test_replay.py: trains the replay's policies
        "recorded",  # tests/policy/test_lerobot_baselines.py: records demonstrations
        "recorded_root",  # tests/scripts/conftest.py: records demonstrations
        "reference",  # tests/scripts/test_dagger.py: an uninterrupted DAgger run
        "replay_ckpt",  # tests/scripts/test_eval.py
        "runs",  # tests/baselines/test_baselines.py: trains every RL baseline
        "selection_run",  # tests/policy/test_selection.py: trains a run's checkpoints
        "seq2seq_ckpt",  # tests/scripts/conftest.py: lerobot-train
    }
)
FAST_TEST_BUDGET_S = 2.0  # an unmarked test slower than this is listed at the end of the run


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if TRAINING_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


_unmarked_slow: list[tuple[str, float]] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.when == "call" and report.duration > FAST_TEST_BUDGET_S and "slow" not in report.keywords:
        _unmarked_slow.append((report.nodeid, report.duration))


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if _unmarked_slow:
        terminalreporter.write_sep("=", f"tests not marked slow that took over {FAST_TEST_BUDGET_S:.0f} s")
        for nodeid, seconds in sorted(_unmarked_slow, key=lambda x: -x[1]):
            terminalreporter.write_line(
                f"{seconds:6.1f} s  {nodeid}  (mark it @pytest.mark.slow, or make it faster)"
            )

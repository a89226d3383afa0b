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

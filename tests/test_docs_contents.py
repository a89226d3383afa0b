"""docs/results.md's table of contents: generated from its headings (tools/docs_contents.py), kept fresh."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_contents", ROOT / "tools" / "docs_contents.py")
assert _spec is not None and _spec.loader is not None
docs_contents = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs_contents)


def test_anchor_follows_github() -> None:
    assert docs_contents.anchor("Why it falls short (`experiments/pose_diagnosis.py`)") == (
        "why-it-falls-short-experimentspose_diagnosispy"
    )
    assert docs_contents.anchor("Current result (0.4.0 defaults)") == "current-result-040-defaults"


def test_repeated_headings_are_numbered_and_code_is_skipped() -> None:
    body = "## A\n### Door-open\n```bash\n## not a heading\n```\n## B\n### Door-open\n"
    assert docs_contents.contents(body) == [
        "- [A](#a)",
        "  - [Door-open](#door-open)",
        "- [B](#b)",
        "  - [Door-open](#door-open-1)",
    ]


def test_missing_markers_are_refused() -> None:
    with pytest.raises(ValueError, match="markers"):
        docs_contents.regenerate("# no contents here\n## A\n")


def test_results_contents_are_fresh() -> None:
    path = ROOT / "docs" / "results.md"
    fix = "run python tools/docs_contents.py docs/results.md"
    assert docs_contents.main(["--check", str(path)]) == 0, fix

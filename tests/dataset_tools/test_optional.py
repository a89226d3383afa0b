"""dataset_tools/optional.py: the optional dependencies, their extras in pyproject.toml, and the error that
names the extra to install."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

from dataset_tools.convert import bags
from dataset_tools.optional import DISTRIBUTION, EXTRAS, MissingExtraError, import_optional

REPO = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


def _name(requirement: str) -> str:
    return requirement.split(">")[0].split("<")[0].split("=")[0].strip().lower().replace("-", "_")


def test_every_optional_dependency_is_an_extra_and_not_a_core_dependency() -> None:
    assert PYPROJECT["project"]["name"] == DISTRIBUTION
    extras = PYPROJECT["project"]["optional-dependencies"]
    core = {_name(r) for r in PYPROJECT["project"]["dependencies"]}
    for module, extra in EXTRAS.items():
        assert module in {_name(r) for r in extras[extra]}, (module, extra)
        assert module not in core, f"{module} is a core dependency, expected only in the [{extra}] extra"


def test_a_missing_module_names_its_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # what an uninstalled import meets
    with pytest.raises(MissingExtraError) as err:
        bags._open(Path("run.bag"))
    assert str(err.value).startswith("reading ROS bags needs rosbags, which is not installed")
    assert f"pip install '{DISTRIBUTION}[bags]'" in str(err.value)
    assert isinstance(err.value, ImportError)


def test_only_the_listed_modules_are_optional() -> None:
    with pytest.raises(ValueError, match="not an optional dependency"):
        import_optional("torch", "training")
    assert import_optional("rosbags.typesys", "a test").Stores is not None

"""One error type for every bad input, naming where the problem is and what was expected.

Validators collect every `Problem` first and raise one `DatasetInputError` listing them all, so a user fixes
a broken recording in one pass instead of one error per run.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input: where (file, episode, row, field) and what was expected."""

    file: str
    episode: str
    row: str
    field: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: episode {self.episode}, row {self.row}, field '{self.field}': {self.message}"


def where(file: object = "-", episode: object = "-", row: object = "-", field: str = "-") -> dict[str, str]:
    """Location kwargs for `Problem`; '-' where a coordinate does not apply (e.g. a missing column)."""
    return {"file": str(file), "episode": str(episode), "row": str(row), "field": field}


class DatasetInputError(ValueError):
    """Raised once with every problem found; `str()` lists them one per line."""

    def __init__(self, problems: list[Problem], header: str = "invalid input") -> None:
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{header} ({len(self.problems)} problem(s)):\n{lines}")


def raise_if(problems: list[Problem], header: str = "invalid input") -> None:
    if problems:
        raise DatasetInputError(problems, header)

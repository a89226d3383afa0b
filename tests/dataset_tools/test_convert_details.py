"""Smaller convert fixes of issue 27 (point 6): a CSV delimiter, a boundary error with that episode's value,
the tf pairs a bag has, the receive-time note on one line."""

from __future__ import annotations

import re

import pandas as pd
import pytest

from dataset_tools.convert import convert
from dataset_tools.errors import DatasetInputError

from .test_convert import check_converted, tabular_mapping, truth, write_mapping


def test_space_separated_csv_with_a_delimiter(tmp_path):
    eps = [truth(s) for s in range(2)]
    (tmp_path / "logs").mkdir()
    for i, e in enumerate(eps):
        text = pd.DataFrame(e["cols"]).to_csv(index=False, sep=" ")
        (tmp_path / "logs" / f"ep_{i}.csv").write_text(text.replace(" ", "  "))  # runs of spaces, as aligned
    mp = write_mapping(tmp_path, tabular_mapping(delimiter=" "))
    convert([tmp_path / "logs"], mp, tmp_path / "out")  # was: one column, every reference missing
    check_converted(tmp_path / "out", eps)


def test_a_semicolon_delimiter_and_a_bad_one(tmp_path):
    e = truth(0)
    (tmp_path / "logs").mkdir()
    pd.DataFrame(e["cols"]).to_csv(tmp_path / "logs" / "ep.csv", index=False, sep=";")
    convert([tmp_path / "logs"], write_mapping(tmp_path, tabular_mapping(delimiter=";")), tmp_path / "out")
    check_converted(tmp_path / "out", [e])
    with pytest.raises(DatasetInputError, match=re.escape("field 'delimiter': 3, expected the CSV column")):
        convert([tmp_path / "logs"], write_mapping(tmp_path, tabular_mapping(delimiter=3)), tmp_path / "o2")

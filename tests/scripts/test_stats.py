"""Wilson score interval against published values and its defining properties."""

from __future__ import annotations

import math
import re

import pytest

from lerobot_seq2seq.scripts.stats import SuccessRate, wilson_interval, z_value

# Newcombe (1998), "Two-sided confidence intervals for the single proportion", Stat. Med. 17:857-872,
# Table I, method 3 (Wilson score, no continuity correction), 4 decimals.
NEWCOMBE = [
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0000, 0.1611),
    (1, 29, 0.0061, 0.1718),
]
# Small-n cases (0/10, 10/10, 5/10 as tabulated for the Wilson interval) and two pins of the closed form at
# z = 1.959964 (the value statsmodels' `proportion_confint(method="wilson")` uses), 4 decimals.
CASES = [
    (0, 10, 0.0000, 0.2775),
    (10, 10, 0.7225, 1.0000),
    (5, 10, 0.2366, 0.7634),
    (1, 10, 0.0179, 0.4042),
    (88, 100, 0.8019, 0.9300),
]


@pytest.mark.parametrize(("k", "n", "low", "high"), NEWCOMBE + CASES)
def test_wilson_known_values(k: int, n: int, low: float, high: float) -> None:
    lo, hi = wilson_interval(k, n)
    assert (round(lo, 4), round(hi, 4)) == (low, high)


def test_wilson_closed_form_and_properties() -> None:
    z = 1.959963984540054
    assert z_value(0.95) == pytest.approx(z, abs=1e-12)
    for n in (1, 7, 50, 200):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            p = k / n
            c = (p + z * z / (2 * n)) / (1 + z * z / n)
            h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
            assert lo == pytest.approx(max(0.0, c - h), abs=1e-12)
            assert hi == pytest.approx(min(1.0, c + h), abs=1e-12)
            assert 0.0 <= lo <= p <= hi <= 1.0
            assert wilson_interval(n - k, n) == pytest.approx((1 - hi, 1 - lo), abs=1e-12)  # symmetric
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    # a wider confidence gives a wider interval
    lo90, hi90 = wilson_interval(30, 40, 0.90)
    lo99, hi99 = wilson_interval(30, 40, 0.99)
    assert lo99 < lo90 and hi90 < hi99


def test_success_rate_string() -> None:
    assert str(SuccessRate.of(176, 200)) == "176/200 = 88.0% [95% CI 82.8, 91.8]"
    assert str(SuccessRate.of(0, 10)) == "0/10 = 0.0% [95% CI 0.0, 27.8]"


def test_wilson_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match=re.escape("n=0, expected at least one episode")):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match=re.escape("successes=11, expected 0 <= successes <= n=10")):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match=re.escape("confidence=1.0, expected a value in (0, 1)")):
        wilson_interval(1, 10, confidence=1.0)

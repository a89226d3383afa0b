"""Small statistics for evaluation reports: the Wilson score interval of a success rate.

Model cards of the field report success over 200-500 episodes with a confidence interval; Wilson's is the
usual choice because, unlike the normal ("Wald") interval, it stays inside [0, 1] and keeps close to its
nominal coverage at 0 or n successes and for small n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any


def z_value(confidence: float = 0.95) -> float:
    """Two-sided standard-normal quantile: 1.959964 for 0.95 (the "1.96" of the tables)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence}, expected a value in (0, 1), e.g. 0.95")
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (low, high) of a binomial proportion successes / n, as fractions in [0, 1].

    centre = (p + z^2 / 2n) / (1 + z^2 / n), half width = z / (1 + z^2 / n) sqrt(p (1 - p) / n + z^2 / 4n^2),
    p = successes / n. Same values as statsmodels' `proportion_confint(..., method="wilson")`.
    """
    if n <= 0:
        raise ValueError(f"n={n}, expected at least one episode")
    if not 0 <= successes <= n:
        raise ValueError(f"successes={successes}, expected 0 <= successes <= n={n}")
    z = z_value(confidence)
    p = successes / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n))
    low, high = max(0.0, centre - half), min(1.0, centre + half)
    # Exact at the edges (floating point would leave 1e-17 instead of 0 or 1).
    return (0.0 if successes == 0 else low), (1.0 if successes == n else high)


@dataclass(frozen=True)
class SuccessRate:
    """successes / n with its Wilson interval (fractions)."""

    successes: int
    n: int
    low: float
    high: float
    confidence: float = 0.95

    @classmethod
    def of(cls, successes: int, n: int, confidence: float = 0.95) -> SuccessRate:
        low, high = wilson_interval(successes, n, confidence)
        return cls(successes, n, low, high, confidence)

    @property
    def rate(self) -> float:
        return self.successes / self.n

    def __str__(self) -> str:
        """e.g. "176/200 = 88.0% [95% CI 82.8, 91.9]"."""
        c = round(self.confidence * 100)
        return (
            f"{self.successes}/{self.n} = {100 * self.rate:.1f}% "
            f"[{c}% CI {100 * self.low:.1f}, {100 * self.high:.1f}]"
        )


def mean_or_nan(values: list[float]) -> float:
    return float(sum(values) / len(values)) if values else float("nan")


def json_safe(x: Any) -> Any:
    """`x` with every non-finite float (NaN, inf) replaced by None, through dicts, lists and tuples: what
    JSON can hold (eval_info.json, deploy_info.json)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    return x

"""Intervals and tests for closed-loop rates, from statsmodels (no hand-written formulas).

* Goal rate (successes of episodes): Wilson score interval.
* Phantom brakes per km (events over km driven): exact Poisson interval (``exact-c``, the
  Garwood interval). Zero events still give an upper bound.
* Stack against stack, phantom brakes per km: the rate ratio with the exact conditional test
  (given the total count, the first stack's count is binomial with p = its share of the km) and
  the matching exact (Clopper-Pearson) interval.
* Stack against stack, goal rate: the difference with the score test and a Newcomb interval.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

from statsmodels.stats.proportion import (
    confint_proportions_2indep,
    proportion_confint,
    test_proportions_2indep,
)
from statsmodels.stats.rates import confint_poisson, test_poisson_2indep

ALPHA = 0.05  # 95 % intervals


def wilson(successes: int, n: int) -> tuple[float, float]:
    """Wilson 95 % interval of a proportion (nan, nan for n = 0)."""
    if n == 0:
        return math.nan, math.nan
    lo, hi = proportion_confint(successes, n, alpha=ALPHA, method="wilson")
    return float(lo), float(hi)


def poisson_rate(count: int, exposure: float) -> dict[str, float]:
    """Rate per unit exposure with its exact 95 % interval (nan where there is no exposure)."""
    if exposure <= 0:
        return {"rate": math.nan, "lo": math.nan, "hi": math.nan}
    lo, hi = confint_poisson(count, exposure, method="exact-c", alpha=ALPHA)
    return {"rate": count / exposure, "lo": float(lo) if count else 0.0, "hi": float(hi)}


def rate_ratio(count1: int, exposure1: float, count2: int, exposure2: float) -> dict[str, Any]:
    """Ratio of two Poisson rates (1 over 2), exact conditional two-sided p-value, 95 % interval.

    With no event in either, nothing tells the rates apart: p-value 1, ratio and interval nan.
    """
    out = {"ratio": math.nan, "lo": math.nan, "hi": math.nan, "p_value": math.nan, "test": "exact-cond"}
    if exposure1 <= 0 or exposure2 <= 0:
        return out
    if count1 + count2 == 0:
        return {**out, "p_value": 1.0}
    with warnings.catch_warnings():  # statsmodels divides by a zero rate (its ratio is inf then)
        warnings.simplefilter("ignore", RuntimeWarning)
        test = test_poisson_2indep(count1, exposure1, count2, exposure2, method="exact-cond")
    # The interval that goes with the test: Clopper-Pearson on the first stack's share of the events,
    # turned into a rate ratio (share / (1 - share) x exposure2 / exposure1).
    p_lo, p_hi = proportion_confint(count1, count1 + count2, alpha=ALPHA, method="beta")
    scale = exposure2 / exposure1

    def to_ratio(share: float) -> float:
        return math.inf if share >= 1.0 else share / (1.0 - share) * scale

    ratio = (count1 / exposure1) / (count2 / exposure2) if count2 else math.inf
    return {**out, "ratio": ratio, "lo": to_ratio(p_lo), "hi": to_ratio(p_hi), "p_value": float(test.pvalue)}


def proportion_difference(k1: int, n1: int, k2: int, n2: int) -> dict[str, Any]:
    """Difference of two proportions (1 minus 2), score-test p-value, Newcomb 95 % interval.

    Two equal proportions of 0 or 1 (where the score statistic is undefined) get p-value 1.
    """
    out = {"difference": math.nan, "lo": math.nan, "hi": math.nan, "p_value": math.nan, "test": "score"}
    if n1 == 0 or n2 == 0:
        return out
    with warnings.catch_warnings():  # statsmodels divides by zero for rates of 0 or 1 (then: nan)
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = confint_proportions_2indep(k1, n1, k2, n2, method="newcomb", compare="diff", alpha=ALPHA)
        p_value = float(test_proportions_2indep(k1, n1, k2, n2, method="score").pvalue)
    if math.isnan(p_value) and k1 * n2 == k2 * n1:
        p_value = 1.0
    return {**out, "difference": k1 / n1 - k2 / n2, "lo": float(lo), "hi": float(hi), "p_value": p_value}

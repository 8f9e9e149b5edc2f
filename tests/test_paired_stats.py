"""Exact rate intervals and tests for paired data against hand values and scipy's binomtest."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from scara_qp.study import stats


def test_clopper_pearson_by_hand() -> None:
    """k = 0: the high end solves (1 - p)^n = 0.025; k = n: the low end solves p^n = 0.025."""
    e = stats.clopper_pearson(0, 10)
    assert e.value == 0.0 and e.low == 0.0 and e.high == pytest.approx(1 - 0.025 ** (1 / 10))
    e = stats.clopper_pearson(50, 50)
    assert e.high == 1.0 and e.low == pytest.approx(0.025 ** (1 / 50))
    # k = 1 of n = 2: P(X >= 1 | p) = 1 - (1 - p)^2 = 0.025 and P(X <= 1 | p) = 1 - p^2 = 0.025
    e = stats.clopper_pearson(1, 2)
    assert e.low == pytest.approx(1 - math.sqrt(0.975)) and e.high == pytest.approx(
        math.sqrt(0.975)
    )
    assert math.isnan(stats.clopper_pearson(0, 0).value)


@pytest.mark.parametrize("k, n", [(0, 1), (3, 7), (25, 50), (44, 50), (49, 50), (100, 100)])
def test_clopper_pearson_is_scipys_exact_interval(k: int, n: int) -> None:
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    e = stats.clopper_pearson(k, n)
    assert (e.low, e.high) == pytest.approx((ci.low, ci.high), abs=1e-12)
    flags = np.arange(n) < k
    assert stats.exact_rate(flags) == e


def test_mcnemar_by_hand_and_against_binomtest() -> None:
    a = np.array([True] * 45 + [False] * 5)
    b = np.ones(50, bool)  # b safe everywhere a is, and on 5 more: 0 vs 5 discordant
    t = stats.mcnemar(a, b)
    assert (t.only_a, t.only_b, t.n) == (0, 5, 50)
    assert t.p == pytest.approx(2 * 0.5**5)  # 0.0625: not significant at 5%
    assert "0 vs 5 discordant of 50" in t.text()
    rng = np.random.default_rng(4)
    for _ in range(20):
        x, y = rng.uniform(size=40) < 0.6, rng.uniform(size=40) < 0.4
        t = stats.mcnemar(x, y)
        d = t.only_a + t.only_b
        assert t.only_a == int((x & ~y).sum()) and t.only_b == int((y & ~x).sum())
        assert t.p == pytest.approx(scipy.stats.binomtest(t.only_a, d, 0.5).pvalue, abs=1e-12)
    # 6 vs 1: p = 2 (1 + 7) / 2^7 = 0.125; concordant pairs do not count; no discordant pair: 1
    six = np.array([True] * 6 + [False] + [True] * 3)
    one = np.array([False] * 6 + [True] + [True] * 3)
    assert stats.mcnemar(six, one).p == pytest.approx(0.125)
    assert stats.mcnemar(six, six).p == 1.0
    with pytest.raises(ValueError):
        stats.mcnemar(six, six[:-1])


def test_paired_difference_resamples_pairs_together() -> None:
    """b = a + 1 on every scenario: every paired resample gives a difference of exactly -1,
    where unpaired resampling of such spread-out values would give a wide interval."""
    a = np.random.default_rng(0).lognormal(0.0, 1.0, 50)
    e = stats.paired_difference(a, a + 1.0)
    assert e.value == pytest.approx(-1.0) and e.low == pytest.approx(-1.0)
    assert e.high == pytest.approx(-1.0) and e.n == 50
    noisy = a + 1.0 + np.random.default_rng(1).normal(0, 0.05, 50)
    e = stats.paired_difference(noisy, a)
    assert e.low < e.value < e.high and e.low > 0.8 and e.high < 1.2
    assert stats.paired_difference(noisy, a) == e  # seeded
    both = stats.paired_difference(np.array([1.0, np.nan, 3.0]), np.array([0.0, 1.0, 1.0]))
    assert both.n == 2 and both.value == pytest.approx(1.5)

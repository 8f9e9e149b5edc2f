"""Statistics over a population of runs: rates and medians with seeded 95% bootstrap confidence
intervals, Dolan-More performance profiles, Pareto fronts. Pure functions of arrays."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.stats

CONFIDENCE = 0.95
RESAMPLES = 2000
SEED = 0  # every interval is drawn from this seed: the same table gives the same intervals


@dataclass(frozen=True)
class Estimate:
    """A statistic of n samples and its bootstrap confidence interval [low, high]."""

    value: float
    low: float
    high: float
    n: int

    def text(self, scale: float = 1.0, digits: int = 3, percent: bool = False) -> str:
        """'v [lo, hi]' with three significant digits (or percent with one decimal); '-' for
        no samples."""
        if self.n == 0 or math.isnan(self.value):
            return "-"
        if percent:
            v, lo, hi = (100 * x for x in (self.value, self.low, self.high))
            return f"{v:.1f}% [{lo:.1f}, {hi:.1f}]"
        v, lo, hi = (scale * x for x in (self.value, self.low, self.high))
        return f"{v:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"


def bootstrap(
    values: np.ndarray,
    statistic: Callable[..., np.ndarray],
    *,
    seed: int = SEED,
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
) -> Estimate:
    """statistic(values) and its percentile bootstrap interval (scipy.stats.bootstrap, seeded).
    statistic takes an axis keyword (np.median, np.mean). Non-finite values are left out. With
    one sample, or all samples equal, the interval is that value: resampling cannot vary it
    (for a rate of 0 or 1 see rule_of_three)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    value = float(statistic(v, axis=-1))
    if v.size == 1 or np.all(v == v[0]):
        return Estimate(value, value, value, int(v.size))
    res = scipy.stats.bootstrap(
        (v,),
        statistic,
        n_resamples=resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return Estimate(value, float(ci.low), float(ci.high), int(v.size))


def rate(flags: np.ndarray, **kw) -> Estimate:
    """The share of true flags (a rate in [0, 1]) with its bootstrap interval."""
    return bootstrap(np.asarray(flags, dtype=float), np.mean, **kw)


def median(values: np.ndarray, **kw) -> Estimate:
    """The median with its bootstrap interval."""
    return bootstrap(values, np.median, **kw)


def rule_of_three(n: int, confidence: float = CONFIDENCE) -> float:
    """The exact one-sided upper bound on a failure rate when none of n runs failed
    (Clopper-Pearson: 1 - (1 - confidence)^(1/n), about 3/n at 95%)."""
    return 1.0 - (1.0 - confidence) ** (1.0 / n) if n else math.nan


def iqr(values: np.ndarray) -> tuple[float, float]:
    """(25th, 75th) percentiles of the finite values (nan where none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return math.nan, math.nan
    return float(np.percentile(v, 25)), float(np.percentile(v, 75))


def performance_profile(times: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Dolan-More profiles. times (P, S): cost of solver s on problem p, inf (or nan) where it
    failed. Returns (S, T): the share of problems on which each solver is within a factor tau
    of the best solver on that problem, for each tau of taus (T,). Problems no solver solved
    count as failures for all."""
    t = np.where(np.isfinite(times), times, np.inf)
    best = t.min(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isfinite(best), t / best, np.inf)
    return (ratio[:, :, None] <= np.asarray(taus)[None, None, :]).mean(axis=0)


def pareto_front(x: np.ndarray, y: np.ndarray, rtol: float = 0.0) -> np.ndarray:
    """(K,) bool: points not dominated when both x and y are to be small. A point is dominated
    when another is no worse in both and better in one, where values within rtol of each other
    (relative to the larger magnitude) count as equal: a difference below the metrics'
    precision neither puts a point on the front nor takes it off. Non-finite points are never
    on it."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = ok.copy()

    def better(v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(no worse than v[k], better than v[k]) of every v, beyond the tolerance."""
        tol = rtol * np.maximum(np.abs(v), abs(v[k]))
        return v <= v[k] + tol, v < v[k] - tol

    for k in np.flatnonzero(ok):
        (x_ok, x_better), (y_ok, y_better) = better(x, k), better(y, k)
        front[k] = not (ok & x_ok & y_ok & (x_better | y_better)).any()
    return front

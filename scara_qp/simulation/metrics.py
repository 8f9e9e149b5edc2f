"""Headline metrics of a Trace, as DESIGN.md defines them. Every value is a plain float or int."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..backends.kkt import _violation
from ..core.jit import njit
from ..model.clearance import links_crossed
from ..model.problem import Builder, _scaled_rows, _setup
from .simulate import FALLBACKS, Trace

WARMUP_STEPS = 10  # timing statistics skip the first steps (JIT, caches, workspace setup)
SAFETY_TOL = 1e-4  # [m] a run is safe when its guarded distance never goes below d0 - this
SLACK_FLOOR = 1e-9  # row violations below this (exact solvers' rounding) are no barrier slack


def _stats(prefix: str, values: np.ndarray) -> dict[str, float]:
    """median, p95, p99 and max of values (nan where empty or all nan)."""
    v = values[np.isfinite(values)]
    if not v.size:
        return {f"{prefix}_{k}": np.nan for k in ("median", "p95", "p99", "max")}
    return {
        f"{prefix}_median": float(np.median(v)),
        f"{prefix}_p95": float(np.percentile(v, 95)),
        f"{prefix}_p99": float(np.percentile(v, 99)),
        f"{prefix}_max": float(v.max()),
    }


def tracking(trace: Trace) -> dict[str, float]:
    """Tracking error [m]: RMS over robots and time, max, and max over the final 20% of the run."""
    e = trace.tracking_error
    tail = e[int(0.8 * e.shape[0]) :]
    return {
        "tracking_rms": float(np.sqrt(np.mean(e**2))),
        "tracking_max": float(e.max()),
        "tracking_final_max": float(tail.max()),
    }


def crossings(trace: Trace) -> np.ndarray:
    """(S,) bool: the steps at whose start links of two robots intersect (clearance.links_crossed:
    true segment distance 0). A crossed pair's link clearance is 0 and its depth d0 - 0 = d0 is
    a cap, not a depth; capsule rows cannot see such a pair (the closest point of a link lies
    on the other), so crossings are counted apart."""
    return links_crossed(trace.scenario.arms, trace.q)


def _longest(flags: np.ndarray) -> int:
    """The length of the longest stretch of consecutive true flags."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int((ends - starts).max(initial=0))


def safety(trace: Trace) -> dict[str, float]:
    """Point distance and link clearance [m]; steps below d0, their fraction and the worst depth;
    the same for the distance the run's model guards (link clearance for capsules, else point
    distance): `guarded_*`; steps with links crossed (`crossed_steps`) and the longest such
    stretch [s] (`crossed_longest_s`)."""
    d0, S = trace.scenario.d0, trace.n_steps
    crossed = crossings(trace)
    out: dict[str, float] = {
        "crossed_steps": int(crossed.sum()),
        "crossed_longest_s": _longest(crossed) * trace.scenario.dt,
    }
    link = trace.min_link_clearance
    guarded = link if trace.scenario.model == "capsules" else trace.min_point_distance
    for key, series in (("point", trace.min_point_distance), ("link", link), ("guarded", guarded)):
        below = series < d0
        name = {"point": "min_point_distance", "link": "min_link_clearance"}.get(key)
        out[name or "min_guarded_distance"] = float(series.min())
        out[f"{key}_violations"] = int(below.sum())
        out[f"{key}_violation_fraction"] = float(below.sum() / S)
        out[f"{key}_violation_depth"] = float(max(0.0, d0 - series.min()))
    return out


def barrier_slack(trace: Trace) -> np.ndarray:
    """(S,) [m] the applied command's barrier violation in length units. A row violated by v
    (paper scaling: v = g x - k1 h [m^2/s], g x = -dh/dt) gives dh/dt = -k1 (h + v / k1): the
    command keeps the barrier of the smaller clearance D' with D'^2 = D^2 - 2 v / k1, so it
    gives up D - D' = D - sqrt(D^2 - 2 v / k1) (about v / (k1 D); all of D where 2 v / k1 >
    D^2) whatever the row's scaling. Rows are rebuilt with paper scaling at the steps whose
    recorded violation (in the QP's own row units) passes SLACK_FLOOR; the others count 0."""
    sc = trace.scenario
    out = np.zeros(trace.n_steps)
    steps = np.flatnonzero(trace.max_violation > SLACK_FLOOR)
    if not steps.size:
        return out
    b = Builder(replace(sc, rows="paper"))
    D, k1 = b.clearance, sc.gain
    v = np.empty(steps.size)
    q, t, dq = (np.ascontiguousarray(a, float) for a in (trace.q, trace.t, trace.dq))
    _paper_violations(b._params, b._table, b.pairs, b._reach, b._feat, q, t, dq, steps,
                      b._rows_f, b._rows_i, v)  # fmt: skip
    out[steps] = D - np.sqrt(np.maximum(D * D - 2.0 * v / k1, 0.0))
    return out


@njit
def _paper_violations(params, table, pairs, reach, feat, q, t, dq, steps, rows_f, rows_i, v):
    """v[s] = max((G dq - h)+) over the rows the builder (its arrays) emits at step k = steps[s]
    (q[k] (N, 2) [rad], t[k] [s]) for the applied command dq[k] (2N,): the compiled loop's build
    (_setup, _scaled_rows) and the rows' part of kkt._violation (no box), one step at a time,
    without a QP object per step."""
    free = np.full(dq.shape[1], np.inf)
    for s in range(steps.shape[0]):
        k = steps[s]
        P, J, H, f, limits, out = _setup(params, table, reach, q[k], t[k], rows_f, rows_i)
        m = _scaled_rows(params, P, J, H, pairs, feat, limits, out, rows_f, rows_i)
        rows = rows_i[:m, :4], rows_f[:m, :4], rows_f[:m, 4]
        v[s] = _violation(*rows, -free, free, dq[k], 0.0)[0]


def solution_quality(trace: Trace) -> dict[str, float]:
    """Constraint violation of the applied command (in row units, and as barrier slack [m],
    see barrier_slack), KKT residuals and optimality error (max and median over steps, nan
    where the backend reports no duals or the reference was off)."""
    out = {
        "max_constraint_violation": float(trace.max_violation.max()),
        "barrier_slack_max": float(barrier_slack(trace).max(initial=0.0)),
    }
    for key in ("primal", "dual", "gap", "opt_error"):
        v = getattr(trace, key)
        finite = v[np.isfinite(v)]
        out[f"{key}_max"] = float(finite.max()) if finite.size else np.nan
        out[f"{key}_median"] = float(np.median(finite)) if finite.size else np.nan
    return out


def timing(trace: Trace, warmup: int = WARMUP_STEPS) -> dict[str, float]:
    """Build, solve and whole-step wall time [us] and the solver's own time [us] after warm-up."""
    w = min(warmup, max(trace.n_steps - 1, 0))
    out: dict[str, float] = {"warmup_steps": w}
    for key in ("build", "solve", "step"):
        out |= _stats(f"{key}_us", getattr(trace, f"{key}_ns")[w:] / 1e3)
    out |= _stats("solver_us", trace.solver_time[w:] * 1e6)
    return out


def outcomes(trace: Trace) -> dict[str, float]:
    """Status counts, fallback counts and iterations."""
    statuses, counts = np.unique(trace.status.astype(str), return_counts=True)
    out: dict[str, float] = {f"status_{s}": int(c) for s, c in zip(statuses, counts, strict=True)}
    out["steps"] = trace.n_steps
    out["fallbacks"] = int((trace.fallback > 0).sum())
    for k, name in enumerate(FALLBACKS[1:], start=1):
        out[f"fallback_{name}"] = int((trace.fallback == k).sum())
    out["iterations_median"] = float(np.median(trace.iterations))
    out["iterations_p95"] = float(np.percentile(trace.iterations, 95))
    out["iterations_mean"] = float(np.mean(trace.iterations))
    out["active_steps"] = int((trace.active > 0).sum())
    out["max_multiplier"] = float(np.nanmax(trace.max_multiplier, initial=0.0))
    return out


def summarize(trace: Trace) -> dict[str, float]:
    """Every headline metric of a run in one flat dict."""
    return (
        tracking(trace) | safety(trace) | solution_quality(trace) | timing(trace) | outcomes(trace)
    )


def per_robot_tracking(trace: Trace) -> dict[str, list[float]]:
    """Per robot: tracking RMS and max over the final 20% [m]."""
    e = trace.tracking_error
    tail = e[int(0.8 * e.shape[0]) :]
    return {
        "tracking_rms": np.sqrt(np.mean(e**2, axis=0)).tolist(),
        "tracking_final_max": tail.max(axis=0).tolist(),
    }

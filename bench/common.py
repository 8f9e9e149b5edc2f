"""Shared pieces of the speed benchmarks: the scenarios and backends they use, recording a
closed-loop QP sequence once, replaying it through a backend, and timing helpers."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from functools import cache

import numpy as np

from scara_qp import QP, Scenario, Trace, simulate
from scara_qp.backends import available, make_backend, timed_solve
from scara_qp.model import scenario

# The two recorded sequences of target 2 and of the pytest-benchmark suite: (name, overrides).
# paper-encounter's barrier rows appear from step ~900 and bind from ~1900: 3 s covers both.
SMALL = ("paper-encounter", ("duration=3",))
LARGE = ("grid-32", ("duration=0.4",))  # cull on (the default); ~40-50 rows, ~10 active
RECORDER = "daqp"  # the backend whose closed loop makes the recorded sequences
# The scaling study's backends (target 4) and the linear algebra each runs on: dense matrices
# (daqp and piqp of the present rows, proxqp of a window of rows), sparse ones (a fixed pattern
# over a window of rows, patterns.Window), or none (the rnn's compiled kernel reads the rows).
KIND = {
    "daqp": "dense",
    "daqp:structured=false": "dense",  # to show what the structured form buys at scale
    "proxqp": "dense",
    "piqp": "dense",
    "osqp": "sparse",
    "clarabel": "sparse",
    "piqp:sparse=true": "sparse",
    "rnn": "matrix-free",
}
FAST = tuple(KIND)


def replay_specs() -> list[str]:
    """Every installed registry backend, plus PIQP's sparse variant (target 2)."""
    names = available()
    return names + (["piqp:sparse=true"] if "piqp" in names else [])


@cache
def load(name: str, overrides: tuple[str, ...] = ()) -> Scenario:
    return scenario.load(name, list(overrides))


@cache
def record(name: str, overrides: tuple[str, ...] = ()) -> Trace:
    """Simulate once with RECORDER, keeping every step's QP (cached per process)."""
    return simulate(load(name, overrides), make_backend(RECORDER), keep_qps=True)


def fresh(qp: QP) -> QP:
    """A copy of qp without the dense H and G an earlier solve cached on it (QP.H and QP.G are
    cached properties): a replayed QP then costs a backend what a new step's QP does."""
    return dataclasses.replace(qp)


@dataclass(frozen=True)
class Replay:
    """One backend's pass over a QP sequence, in order (warm starts included).
    wall_ns (S,) timed_solve's wall time; own_s (S,) the solver's own time [s] (nan if none)."""

    wall_ns: np.ndarray
    own_s: np.ndarray
    status: np.ndarray
    x: np.ndarray


def replay(spec: str, qps: list[QP], dt: float) -> Replay:
    """Solve fresh copies of qps in order with one new backend instance (start(dt) first)."""
    b = make_backend(spec)
    b.start(dt)
    S = len(qps)
    wall, own = np.zeros(S, dtype=np.int64), np.full(S, np.nan)
    status = np.empty(S, dtype=object)
    x = np.zeros((S, qps[0].n)) if S else np.zeros((0, 0))
    for k, qp in enumerate(qps):
        sol, wall[k] = timed_solve(b, fresh(qp))
        if sol.solver_time is not None:
            own[k] = sol.solver_time
        status[k], x[k] = sol.status.value, sol.x
    return Replay(wall, own, status, x)


def per_call_ns(fn, args_list: list[tuple], repeat: int = 1) -> np.ndarray:
    """Wall time [ns] of fn(*args) for each args (each timed alone; `repeat` passes)."""
    clock = time.perf_counter_ns
    out = np.zeros(repeat * len(args_list), dtype=np.int64)
    k = 0
    for _ in range(repeat):
        for args in args_list:
            t0 = clock()
            fn(*args)
            out[k] = clock() - t0
            k += 1
    return out


def med_us(ns) -> float:
    return float(np.median(np.asarray(ns, float))) / 1e3


def p95_us(ns) -> float:
    return float(np.percentile(np.asarray(ns, float), 95)) / 1e3


def log_slope(n: np.ndarray, t: np.ndarray) -> float:
    """Least-squares slope of log t against log n (nan with fewer than two points)."""
    n, t = np.asarray(n, float), np.asarray(t, float)
    ok = np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])

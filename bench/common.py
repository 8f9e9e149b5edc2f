"""Shared pieces of the speed benchmarks: the scenarios and backends they use, recording a
closed-loop QP sequence once, replaying it through a backend, and summary statistics."""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache

import numpy as np

from scara_qp import scenario
from scara_qp.backends import available, make_backend, timed_solve
from scara_qp.problem import QP
from scara_qp.scenario import Scenario
from scara_qp.simulate import Trace, simulate

# The two recorded sequences of target 2 and of the pytest-benchmark suite: (name, overrides).
# paper-encounter's barrier rows appear from step ~900 and bind from ~1900: 3 s covers both.
SMALL = ("paper-encounter", ("duration=3",))
LARGE = ("grid-32", ("duration=0.4",))  # cull on (the default); ~40-50 rows, ~10 active
RECORDER = "daqp"  # the backend whose closed loop makes the recorded sequences
# The scaling study's backends (target 4) and how each holds the QP: dense matrices of the
# present rows, sparse matrices (a fixed pattern over the candidate rows), or neither (the rnn's
# compiled kernel reads the row pieces).
KIND = {
    "daqp": "dense",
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


@dataclass(frozen=True)
class Recording:
    """A closed-loop run and its QP sequence."""

    scenario: Scenario
    trace: Trace

    @property
    def qps(self) -> list[QP]:
        return self.trace.qps


@cache
def record(name: str, overrides: tuple[str, ...] = (), backend: str = RECORDER) -> Recording:
    """Simulate once with `backend`, keeping every step's QP (cached per process)."""
    sc = load(name, overrides)
    return Recording(sc, simulate(sc, make_backend(backend), keep_qps=True))


@dataclass(frozen=True)
class Replay:
    """One backend's pass over a QP sequence, in order (warm starts included).
    wall_ns (S,) timed_solve's wall time; own_s (S,) the solver's own time [s] (nan if none)."""

    spec: str
    wall_ns: np.ndarray
    own_s: np.ndarray
    status: np.ndarray
    x: np.ndarray


def replay(spec: str, qps: list[QP], dt: float, backend=None) -> Replay:
    """Solve qps in order with one fresh backend instance (start(dt) first)."""
    b = make_backend(spec) if backend is None else backend
    b.start(dt)
    S = len(qps)
    wall, own = np.zeros(S, dtype=np.int64), np.full(S, np.nan)
    status = np.empty(S, dtype=object)
    x = np.zeros((S, qps[0].n)) if S else np.zeros((0, 0))
    for k, qp in enumerate(qps):
        sol, wall[k] = timed_solve(b, qp)
        if sol.solver_time is not None:
            own[k] = sol.solver_time
        status[k], x[k] = sol.status.value, sol.x
    return Replay(spec, wall, own, status, x)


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


def log_slope(n: np.ndarray, t: np.ndarray) -> float:
    """Least-squares slope of log t against log n (nan with fewer than two points)."""
    n, t = np.asarray(n, float), np.asarray(t, float)
    ok = np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])

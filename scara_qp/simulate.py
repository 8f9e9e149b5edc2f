"""The closed loop: build the step's QP, solve it, apply x for dt (explicit Euler), record."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .backends import Backend, Status, timed_solve
from .backends.reference import reference_solve
from .clearance import metric_pairs, min_distances
from .fallback import relaxed_solve
from .jit import njit
from .kkt import residuals, violation_and_active
from .problem import QP, Builder
from .scenario import Scenario

USABLE = (Status.SOLVED, Status.INACCURATE, Status.TRACKING)
FALLBACKS = ("none", "relaxed", "stop")
ACTIVE_TOL = 1e-6  # a row counts as active when G x >= h - ACTIVE_TOL


@dataclass(frozen=True)
class Trace:
    """Everything one run recorded, S steps, N robots, n = 2N.

    t (S,) [s]; q (S, N, 2) [rad] at the start of each step; dq (S, n) [rad/s] applied during it;
    ee, ref (S, N, 2) [m] end effector and r_d(t); build_ns, solve_ns, step_ns (S,) wall times;
    solver_time (S,) [s] the solver's own (nan if none); status (S,) Status values; fallback (S,)
    index into FALLBACKS; iterations, rows, active (S,); min_point_distance, min_link_clearance,
    max_violation, max_multiplier (S,) [m, m, -, -]; primal, dual, gap (S,) KKT residuals of
    the backend's own answer; opt_error (S,) ||x - x*||_inf against the reference (nan if off).
    """

    scenario: Scenario
    backend: str
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ee: np.ndarray
    ref: np.ndarray
    build_ns: np.ndarray
    solve_ns: np.ndarray
    step_ns: np.ndarray
    solver_time: np.ndarray
    status: np.ndarray
    fallback: np.ndarray
    iterations: np.ndarray
    rows: np.ndarray
    active: np.ndarray
    min_point_distance: np.ndarray
    min_link_clearance: np.ndarray
    max_violation: np.ndarray
    max_multiplier: np.ndarray
    primal: np.ndarray
    dual: np.ndarray
    gap: np.ndarray
    opt_error: np.ndarray
    qps: list[QP] = field(default_factory=list, repr=False)

    @property
    def n_steps(self) -> int:
        return self.t.shape[0]

    @property
    def tracking_error(self) -> np.ndarray:
        """(S, N) [m] ||r_i - r_d_i||."""
        return np.linalg.norm(self.ee - self.ref, axis=-1)


def simulate(
    scenario: Scenario,
    backend: Backend,
    *,
    steps: int | None = None,
    reference: bool = False,
    keep_qps: bool = False,
    progress=None,
) -> Trace:
    """Run the closed loop for `steps` (default: the scenario's duration) and return the Trace.

    reference: also solve every QP with the high-accuracy reference (off the timing path) for
    the optimality error. keep_qps: keep every step's QP (for dump-qps). progress: a callable
    called with the number of steps done, every 100 steps.
    """
    sc = scenario
    S = sc.n_steps if steps is None else steps
    N, n, dt = sc.n_robots, 2 * sc.n_robots, sc.dt
    builder = Builder(sc)
    pairs = metric_pairs(sc.arms)
    rec = {k: np.zeros(S) for k in Trace.__dataclass_fields__ if k in _SCALAR_FIELDS}
    for k in ("build_ns", "solve_ns", "step_ns", "iterations", "rows", "active", "fallback"):
        rec[k] = np.zeros(S, dtype=np.int64)
    rec["status"] = np.empty(S, dtype=object)
    q_log, dq_log = np.zeros((S, N, 2)), np.zeros((S, n))
    ee_log, ref_log = np.zeros((S, N, 2)), np.zeros((S, N, 2))
    qps: list[QP] = []
    q = sc.q0.copy()
    backend.start(dt)
    duals = backend.reports_duals
    clock = time.perf_counter_ns
    for k in range(S):
        t0 = clock()
        t = k * dt
        qp, pose = builder.assemble(q, t)
        t1 = clock()
        sol, solve_ns = timed_solve(backend, qp)
        x, fb = _apply(sol, qp, backend)
        q_log[k], dq_log[k], ee_log[k] = q, x, pose.end_effector
        q = q + dt * x.reshape(N, 2)
        dist = min_distances(pose, pairs, sc.link_radius)
        rec["min_point_distance"][k], rec["min_link_clearance"][k] = dist
        t2 = clock()
        rec["build_ns"][k], rec["solve_ns"][k], rec["step_ns"][k] = t1 - t0, solve_ns, t2 - t0
        # below: bookkeeping off the timing path
        rec["solver_time"][k] = np.nan if sol.solver_time is None else sol.solver_time
        rec["status"][k], rec["fallback"][k] = sol.status.value, fb
        rec["iterations"][k], rec["rows"][k] = sol.iterations, qp.m
        rec["max_violation"][k], rec["active"][k] = violation_and_active(qp, x, ACTIVE_TOL)
        if qp.m:
            rec["max_multiplier"][k] = np.max(sol.z) if duals and sol.z.size == qp.m else np.nan
        res = residuals(qp, sol.x, sol.z, sol.z_box) if _shaped(sol, qp) else None
        if res is not None:
            rec["primal"][k] = res.primal
            # nan means "no duals reported"; a backend that reports non-finite ones gets inf
            for key, value in (("dual", res.dual), ("gap", res.gap)):
                rec[key][k] = (np.inf if math.isnan(value) else value) if duals else np.nan
        else:
            rec["primal"][k] = rec["dual"][k] = rec["gap"][k] = np.nan
        rec["opt_error"][k] = (
            float(np.abs(sol.x - reference_solve(qp).x).max()) if reference and res else np.nan
        )
        if keep_qps:
            qps.append(qp)
        if progress is not None and (k + 1) % 100 == 0:
            progress(k + 1)
    ref_log[:] = sc.trajectories(np.arange(S) * dt)[0]
    return Trace(
        scenario=sc,
        backend=backend.spec,
        t=np.arange(S) * dt,
        q=q_log,
        dq=dq_log,
        ee=ee_log,
        ref=ref_log,
        qps=qps,
        **rec,
    )


_SCALAR_FIELDS = (
    "solver_time",
    "min_point_distance",
    "min_link_clearance",
    "max_violation",
    "max_multiplier",
    "primal",
    "dual",
    "gap",
    "opt_error",
)


@njit
def _clip_finite(x, lb, ub, out):
    """out = x clipped to [lb, ub]; False (out unusable) if x has a NaN or an infinity."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
        out[i] = min(max(x[i], lb[i]), ub[i])
    return True


def _shaped(sol, qp: QP) -> bool:
    return sol.x.shape == (qp.n,) and sol.z.shape == (qp.m,) and sol.z_box.shape == (qp.n,)


def _apply(sol, qp: QP, backend: Backend) -> tuple[np.ndarray, int]:
    """The command to execute and its FALLBACKS index: the backend's x if usable (clipped to the
    box), else the relaxed QP's, else zero. A failed backend's kept state is reset."""
    x = sol.x
    if sol.status in USABLE and x.shape == (qp.n,):
        clipped = np.empty(qp.n)
        if _clip_finite(np.asarray(x, dtype=float), qp.lb, qp.ub, clipped):
            return clipped, 0
    backend.reset()
    relaxed = relaxed_solve(qp)
    if relaxed is not None:
        return relaxed, 1
    return np.zeros(qp.n), 2

"""The naive path a user without this package writes, as the speed baseline.

`loop_build` evaluates DESIGN.md's formulas for the `points` model with plain Python loops over
robots and point pairs and numpy 2x2 algebra per pair, into dense H, f, G, h (no culling: every
critical-point pair of every robot pair but base-base). `NaiveLoop` is the closed loop such a user
writes around it: build, a fresh dense `qpsolvers.solve_qp(..., solver="daqp")` each step, explicit
Euler, and lists of what happened. tests/test_baselines.py checks that both compute what the
package computes, so the comparison is fair.

`LinkPairBuilder` is the capsules model as it was before its point-to-link rows: one row per link
pair at the pair's closest points, both segment parameters held fixed (4 rows per robot pair).
Measured, it lets nearly parallel links come millimetres inside d0 (the closest pair jumps between
their ends from step to step); it stays here as the speed baseline of the capsule rows, compiled
like the package's builder (same kernels but the rows), so the comparison is of the row sets.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import qpsolvers

from scara_qp import Builder, Scenario
from scara_qp.core.jit import njit
from scara_qp.model.clearance import LINK_PAIRS, disc_gap
from scara_qp.model.geometry import closest_params
from scara_qp.model.problem import _emit, _pack, _setup

# Critical-point pairs (a of robot i, b of robot j) of the points model; base-base is constant.
POINT_PAIRS = [(a, b) for a in range(3) for b in range(3) if (a, b) != (0, 0)]


@dataclass
class DenseQP:
    """min 1/2 x^T H x + f^T x s.t. G x <= h, lb <= x <= ub; keys[r] = (i, j, a, b) of row r;
    ee (N, 2) [m] end effectors; d_min [m] the smallest critical-point distance of the rows."""

    H: np.ndarray
    f: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    keys: list[tuple[int, int, int, int]]
    ee: np.ndarray
    d_min: float


def forward(base: np.ndarray, links: np.ndarray, q: np.ndarray) -> tuple[list, list]:
    """Critical points p0, p1, p2 (2,) [m] and their Jacobians (2, 2) [m/rad] of one robot."""
    l1, l2 = links
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c12, s12 = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
    p0 = base.copy()
    p1 = p0 + np.array([l1 * c1, l1 * s1])
    p2 = p1 + np.array([l2 * c12, l2 * s12])
    J0 = np.zeros((2, 2))
    J1 = np.array([[-l1 * s1, 0.0], [l1 * c1, 0.0]])
    J2 = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    return [p0, p1, p2], [J0, J1, J2]


def desired(sc: Scenario, i: int, t: float) -> tuple[np.ndarray, np.ndarray]:
    """r_d(t), rdot_d(t) (2,) of robot i: c + rho u(phase + omega t) + sweep tri(t / T)."""
    tr = sc.trajectories
    angle = tr.phase[i] + tr.omega[i] * t
    u = np.array([math.cos(angle), math.sin(angle)])
    du = np.array([-u[1], u[0]])
    tau = t / tr.line_period[i] - math.floor(t / tr.line_period[i])
    tri, dtri = (2 * tau, 2.0) if tau < 0.5 else (2 - 2 * tau, -2.0)
    r = tr.center[i] + tr.radius[i] * u + tr.sweep[i] * tri
    rdot = tr.radius[i] * tr.omega[i] * du + tr.sweep[i] * dtri / tr.line_period[i]
    return r, rdot


def loop_build(sc: Scenario, q: np.ndarray, t: float) -> DenseQP:
    """The step's QP at joint angles q (N, 2) [rad], time t [s], by loops (points model)."""
    N, n = sc.n_robots, 2 * sc.n_robots
    bases, links = sc.arms.bases, sc.arms.links
    eps, C0, k1, d0 = sc.regularization, sc.feedback_gain, sc.gain, sc.d0
    points, jacs = [], []
    H, f = np.zeros((n, n)), np.zeros(n)
    for i in range(N):
        P, J = forward(bases[i], links[i], q[i])
        points.append(P)
        jacs.append(J)
        r_d, rdot_d = desired(sc, i, t)
        v = rdot_d - C0 * (P[2] - r_d)
        H[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = J[2].T @ J[2] + eps * np.eye(2)
        f[2 * i : 2 * i + 2] = -J[2].T @ v
    rows, h, keys, d_min = [], [], [], math.inf
    for i in range(N):
        for j in range(i + 1, N):
            for a, b in POINT_PAIRS:
                d = points[i][a] - points[j][b]
                row = np.zeros(n)
                row[2 * i : 2 * i + 2] = -d @ jacs[i][a]
                row[2 * j : 2 * j + 2] = d @ jacs[j][b]
                dd = d @ d
                rows.append(row)
                h.append(0.5 * k1 * (dd - d0**2))
                keys.append((i, j, a, b))
                d_min = min(d_min, math.sqrt(dd))
    G = np.array(rows).reshape(-1, n)
    ee = np.array([P[2] for P in points])
    qmax = sc.qdot_max
    return DenseQP(H, f, G, np.array(h), -qmax, qmax.copy(), keys, ee, d_min)


def naive_solve(qp: DenseQP, solver: str = "daqp") -> np.ndarray:
    """x of the QP by a fresh dense qpsolvers.solve_qp call (zeros if it finds none)."""
    x = qpsolvers.solve_qp(qp.H, qp.f, qp.G, qp.h, lb=qp.lb, ub=qp.ub, solver=solver)
    return np.zeros(qp.f.shape[0]) if x is None else x


@dataclass
class NaiveTrace:
    """q (S, N, 2) [rad] at the start of each step, dq (S, 2N) [rad/s], ee (S, N, 2) [m],
    d_min (S,) [m], step_ns (S,) the wall time of build + solve + Euler + record."""

    q: np.ndarray
    dq: np.ndarray
    ee: np.ndarray
    d_min: np.ndarray
    step_ns: np.ndarray


def naive_run(sc: Scenario, steps: int | None = None, solver: str = "daqp") -> NaiveTrace:
    """The naive closed loop from sc.q0: loop_build, naive_solve, q += dt x, append to lists."""
    S = sc.n_steps if steps is None else steps
    N, dt = sc.n_robots, sc.dt
    q = sc.q0.copy()
    q_log, dq_log, ee_log, dmin_log = [], [], [], []
    step_ns = np.zeros(S, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(S):
        t0 = clock()
        qp = loop_build(sc, q, k * dt)
        x = naive_solve(qp, solver)
        q_log.append(q)
        dq_log.append(x)
        ee_log.append(qp.ee)
        dmin_log.append(qp.d_min)
        q = q + dt * x.reshape(N, 2)
        step_ns[k] = clock() - t0
    return NaiveTrace(
        q=np.array(q_log),
        dq=np.array(dq_log),
        ee=np.array(ee_log),
        d_min=np.array(dmin_log),
        step_ns=step_ns,
    )


class LinkPairBuilder(Builder):
    """The earlier capsule rows (module docstring) for a capsules scenario: a Builder whose
    rows are one closest-point row per link pair; feature_i, feature_j are the two links."""

    def __init__(self, scenario: Scenario) -> None:
        if scenario.model != "capsules":
            raise ValueError(f"LinkPairBuilder needs the capsules model, got {scenario.model}")
        super().__init__(scenario)
        self._kernel = _assemble_link_pairs

    def _row_set(self) -> np.ndarray:
        return LINK_PAIRS


@njit
def _assemble_link_pairs(params, table, pairs, reach, feat, q, t, rows_f, rows_i):
    P, J, H, f, limits, out = _setup(params, table, reach, q, t, rows_f, rows_i)
    m = _link_pair_rows(P, J, pairs, feat, limits, out)
    return _pack(P, J, H, f, rows_f, rows_i, m)


@njit
def _link_pair_rows(P, J, pairs, feat, limits, out):
    """Per robot pair (culled as the package's rows are), per link pair (a, b) of feat: d =
    the closest points' difference, the parameters (s, t) held fixed for the Jacobians."""
    m = 0
    cull, reach, centre, radius = limits[3], limits[4], limits[5], limits[6]
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        if cull and disc_gap(centre, radius, i, j) >= reach[p]:
            continue
        for k in range(feat.shape[0]):
            a, b = feat[k, 0], feat[k, 1]
            s, t = closest_params(
                P[i, a, 0], P[i, a, 1], P[i, a + 1, 0], P[i, a + 1, 1],
                P[j, b, 0], P[j, b, 1], P[j, b + 1, 0], P[j, b + 1, 1],
            )  # fmt: skip
            d0 = (
                (1 - s) * P[i, a, 0]
                + s * P[i, a + 1, 0]
                - (1 - t) * P[j, b, 0]
                - t * P[j, b + 1, 0]
            )
            d1 = (
                (1 - s) * P[i, a, 1]
                + s * P[i, a + 1, 1]
                - (1 - t) * P[j, b, 1]
                - t * P[j, b + 1, 1]
            )
            rid, far = feat.shape[0] * p + k, reach[p]
            m = _emit(d0, d1, J, i, a, a + 1, s, j, b, b + 1, t, a, b, rid, far, limits, out, m)
    return m

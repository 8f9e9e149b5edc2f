"""The high-accuracy reference solve x* of a QP, for the optimality error ||x - x*||_inf.

Off the timing path, and never the solver under test: the references, in order, are an exact
active-set solve with DAQP (cold, primal_tol 1e-12, its default dual_tol 1e-12), quadprog
(exact dual active set; where installed) and Clarabel at tol 1e-10 made exact by an active-set
polish (below), less the one whose package solves for the backend being measured (`avoid`).
So every install has an exact reference for every backend: DAQP's, without quadprog, is the
polished Clarabel. The first is taken when its KKT residuals (kkt.residuals: primal, dual, gap)
are under TOL; otherwise the next gives a second opinion and the answer with the smaller largest
residual is kept. The status is SOLVED when that answer meets TOL, otherwise the better solver's
own status (INACCURATE if it said solved). Each answer says which solver gave it (`by`).

The polish: the rows an interior-point answer holds active (multiplier above slack, bounds
alike) are taken as equalities and the KKT system of that equality-constrained QP is solved by
one linear solve; where a multiplier comes out negative the row leaves the set, where a row
left out is violated it joins (a primal active-set step, at most POLISH_STEPS), until both
hold: then the answer is the exact minimiser to rounding (measured: DAQP's answers agree with
it to 2e-14 on 3 s of paper-encounter and of grid-4 capsules, where Clarabel's own x was off by
up to 1.3e-4 with KKT residuals of 7e-11). It replaces Clarabel's answer where its largest KKT
residual is the smaller.
"""

from __future__ import annotations

import importlib.util
from collections import Counter
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..model.problem import QP
from .base import Solution, Status, failed
from .clarabel import STATUS as CLARABEL_STATUS
from .daqp import DAQP_INF
from .daqp import STATUS as DAQP_STATUS
from .kkt import residuals

TOL = 1e-8  # largest KKT residual a reference answer may have


@dataclass(frozen=True, slots=True)
class Reference(Solution):
    """A reference answer and `by`, the solver that gave it ('clarabel+polish': Clarabel's
    answer polished on its active set)."""

    by: str = ""


def _daqp(qp: QP) -> Solution:
    import daqp

    bu = np.concatenate([qp.ub, qp.h])
    bl = np.concatenate([qp.lb, np.full(qp.m, -DAQP_INF)])
    sense = np.zeros(qp.n + qp.m, dtype=np.int32)
    x, _, flag, info = daqp.solve(qp.H, qp.f, qp.G, bu, bl, sense, primal_tol=1e-12)
    status = DAQP_STATUS.get(flag, Status.FAILED)
    if flag < 0 or not np.isfinite(x).all():
        return failed(qp, status if flag < 0 else Status.FAILED)
    lam = info["lam"]
    return Solution(x, lam[qp.n :], lam[: qp.n], status, int(info["iterations"]))


def _clarabel(qp: QP) -> Solution:
    import clarabel

    n, m = qp.n, qp.m
    eye = sp.identity(n, format="csc")
    A = sp.vstack([qp.G_sparse, eye, -eye], format="csc")
    b = np.concatenate([qp.h, qp.ub, -qp.lb])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sp.triu(qp.H_sparse, format="csc"), qp.f, A, b, [clarabel.NonnegativeConeT(m + 2 * n)], s
    )
    res = solver.solve()
    status = CLARABEL_STATUS.get(str(res.status), Status.FAILED)
    x, z = np.array(res.x), np.array(res.z)
    if not np.isfinite(x).all() or status in (Status.INFEASIBLE, Status.FAILED):
        return failed(qp, status)
    return Solution(x, z[:m], z[m : m + n] - z[m + n :], status, int(res.iterations))


def polish(qp: QP, sol: Solution) -> Solution | None:
    """sol made exact on its active set (see the module docstring), or None where no active set
    within POLISH_STEPS changes gives nonnegative multipliers and a feasible x."""
    n, m = qp.n, qp.m
    eye = np.eye(n)
    A = np.vstack([qp.G, eye, -eye])  # every inequality, A v <= b: rows, upper, lower bounds
    b = np.concatenate([qp.h, qp.ub, -qp.lb])
    y0 = np.concatenate([sol.z, np.maximum(sol.z_box, 0.0), np.maximum(-sol.z_box, 0.0)])
    work = y0 > b - A @ sol.x  # active: the multiplier is above the slack
    for _ in range(POLISH_STEPS):
        rows = np.flatnonzero(work)
        x, y = _equality_qp(qp, A[rows], b[rows])
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            return None
        violation = A @ x - b
        violation[rows] = -np.inf
        if y.size and y.min() < 0:  # a primal active-set step: drop the most negative one
            work[rows[np.argmin(y)]] = False
        elif violation.max() > 0:  # ... or add the most violated one
            work[np.argmax(violation)] = True
        else:
            full = np.zeros(m + 2 * n)
            full[rows] = y
            return Solution(
                x, full[:m], full[m : m + n] - full[m + n :], sol.status, sol.iterations
            )
    return None


POLISH_STEPS = 20  # active-set changes a polish may make (1 on a non-degenerate answer)


def _equality_qp(qp: QP, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and the multipliers y of min 1/2 x'Hx + f'x s.t. A x = b: one KKT solve by least
    squares (dependent rows stay solvable) and one step of iterative refinement."""
    n, k = qp.n, A.shape[0]
    K = np.block([[qp.H, A.T], [A, np.zeros((k, k))]])
    rhs = np.concatenate([-qp.f, b])
    xy = np.linalg.lstsq(K, rhs, rcond=None)[0]
    xy += np.linalg.lstsq(K, rhs - K @ xy, rcond=None)[0]
    return xy[:n], xy[n:]


def _worst(qp: QP, sol: Solution) -> float:
    """The largest KKT residual of sol (inf when it has no usable answer)."""
    if sol.status not in (Status.SOLVED, Status.INACCURATE):
        return np.inf
    r = residuals(qp, sol.x, sol.z, sol.z_box)
    return max(r.primal, r.dual, r.gap)


def _quadprog(qp: QP) -> Solution:
    from .quadprog import Quadprog

    return Quadprog().solve(qp)


REFERENCES = {"daqp": _daqp, "quadprog": _quadprog, "clarabel": _clarabel}


def reference_solve(qp: QP, avoid: str | None = None) -> Reference:
    """x* of qp to KKT residuals under TOL, with its duals and the solver that gave it, by a
    solver other than the package `avoid` (see the module docstring)."""
    names = [k for k in REFERENCES if k != avoid and importlib.util.find_spec(k) is not None]
    best, by, worst = None, "", np.inf
    for name in names:
        sol = REFERENCES[name](qp)
        w = _worst(qp, sol)
        if name == "clarabel" and sol.status in (Status.SOLVED, Status.INACCURATE):
            polished = polish(qp, sol)
            if polished is not None and (wp := _worst(qp, polished)) < w:
                sol, w, name = polished, wp, "clarabel+polish"
        if best is None or w < worst:
            best, by, worst = sol, name, w
        if worst < TOL:
            break
    if worst < TOL:
        status = Status.SOLVED
    else:
        status = Status.INACCURATE if best.status is Status.SOLVED else best.status
    return Reference(best.x, best.z, best.z_box, status, best.iterations, by=by)


def describe(by: list[str]) -> str:
    """One text of the solvers that gave a run's references ('quadprog'; 'daqp 2990 steps,
    clarabel+polish 10 steps' where they differ; '' for none)."""
    counts = Counter(by).most_common()
    if len(counts) <= 1:
        return counts[0][0] if counts else ""
    return ", ".join(f"{name} {count} steps" for name, count in counts)

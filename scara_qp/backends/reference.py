"""The high-accuracy reference solve x* of a QP, for the optimality error ||x - x*||_inf.

Off the timing path, and never the solver under test: the references, in order, are an exact
active-set solve with DAQP (cold, primal_tol 1e-12, its default dual_tol 1e-12), quadprog
(exact dual active set; where installed) and Clarabel at tol 1e-10, less the one whose package
solves for the backend being measured (`avoid`). The first is taken when its KKT residuals
(scara_qp.kkt.residuals: primal, dual, gap) are under TOL; otherwise the next gives a second
opinion and the answer with the smaller largest residual is kept. The status is SOLVED when
that answer meets TOL, otherwise the better solver's own status (INACCURATE if it said solved).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import scipy.sparse as sp

from ..model.problem import QP
from .base import Solution, Status, failed
from .clarabel import STATUS as CLARABEL_STATUS
from .daqp import DAQP_INF
from .daqp import STATUS as DAQP_STATUS
from .kkt import residuals

TOL = 1e-8  # largest KKT residual a reference answer may have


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


def reference_solve(qp: QP, avoid: str | None = None) -> Solution:
    """x* of qp to KKT residuals under TOL, with its duals, by a solver other than the package
    `avoid` (see the module docstring)."""
    names = [k for k in REFERENCES if k != avoid and importlib.util.find_spec(k) is not None]
    best, worst = None, np.inf
    for name in names:
        sol = REFERENCES[name](qp)
        w = _worst(qp, sol)
        if best is None or w < worst:
            best, worst = sol, w
        if worst < TOL:
            break
    if worst < TOL:
        status = Status.SOLVED
    else:
        status = Status.INACCURATE if best.status is Status.SOLVED else best.status
    return Solution(best.x, best.z, best.z_box, status, best.iterations)

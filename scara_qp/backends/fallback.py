"""What the simulator applies when a backend gives no usable answer (infeasible, failed, NaN).

1. relaxed: the same QP with one slack s >= 0 on every barrier row, G x - s <= h, penalised by
   W2 s^2 / 2 + W1 s: always feasible (x = 0, s = max(-h)+), and its minimiser pushes the
   deepest pair back out at the largest rate the box allows. Solved by Clarabel (robust to
   a singular H).
2. stop: if the relaxed QP fails too, x = 0 (the arms hold still).
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

from ..model.problem import QP

W2, W1 = 1e6, 1e3


def relaxed_solve(qp: QP) -> np.ndarray | None:
    """x (n,) of the slack-relaxed QP, or None if that fails too."""
    n, m = qp.n, qp.m
    P = sp.block_diag([qp.H_sparse, sp.csc_matrix([[W2]])], format="csc")
    q = np.concatenate([qp.f, [W1]])
    eye = sp.eye(n + 1, format="csc")
    slack = sp.csc_matrix(np.full((m, 1), -1.0))
    A = sp.vstack([sp.hstack([qp.G_sparse, slack]), eye, -eye], format="csc")
    b = np.concatenate([qp.h, qp.ub, [np.inf], -qp.lb, [0.0]])
    finite = np.isfinite(b)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    try:
        solver = clarabel.DefaultSolver(
            sp.triu(P, format="csc"),
            q,
            A[finite],
            b[finite],
            [clarabel.NonnegativeConeT(int(finite.sum()))],
            settings,
        )
        sol = solver.solve()
    except Exception:  # any solver-side failure leads to the stop fallback
        return None
    x = np.asarray(sol.x)[:n]
    if sol.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
        return None
    return np.clip(x, qp.lb, qp.ub) if np.isfinite(x).all() else None

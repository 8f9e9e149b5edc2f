"""quadprog (Goldfarb-Idnani dual active set, dense) through quadprog.solve_qp. GPL: an optional
extra (pip install 'scara-qp[all-solvers]').

quadprog minimises 1/2 x^T H x - a^T x subject to C^T x >= b, so a = -f and the constraints go
in as C^T = [I; -I; -G], b = [lb; -ub; -h]; C^T is written into a C-order buffer (its transpose
C is then Fortran-ordered, the layout quadprog copies into). Its lagrangian (>= 0, one per
column of C) gives z_lb, z_ub and z. quadprog keeps no workspace and has neither a warm start
nor a tolerance: no options. It needs H positive definite (regularization > 0 gives that); a
singular H comes back FAILED, inconsistent constraints INFEASIBLE. quadprog reports no solve
time (solver_time None).
"""

from __future__ import annotations

import numpy as np

from ..model.problem import QP
from .base import Backend, Solution, Status, failed
from .patterns import block_slots, same_pattern
from .registry import register

# quadprog's two failures, by the message of the ValueError it raises.
STATUS = {
    "constraints are inconsistent, no solution": Status.INFEASIBLE,
    "matrix G is not positive definite": Status.FAILED,
}


@register
class Quadprog(Backend):
    """quadprog 0.1 on dense data, cold every step (no options)."""

    name = "quadprog"
    package = "quadprog"
    options = {}

    def reset(self) -> None:
        self._candidates: np.ndarray | None = None

    def _setup(self, qp: QP) -> None:
        """Buffers for H, for C^T (2n + R, n) with its box rows filled and for b; the columns
        of each candidate row."""
        from quadprog import solve_qp

        n, R = qp.n, qp.n_candidates
        self._solve_qp = solve_qp
        self._H, self._hslots = np.zeros((n, n)), block_slots(n // 2)
        self._Ct = np.zeros((2 * n + R, n))
        self._Ct[:n] = np.eye(n)
        self._Ct[n : 2 * n] = -np.eye(n)
        self._b = np.zeros(2 * n + R)
        cols = 2 * qp.candidates[:, [0, 0, 1, 1]] + [0, 1, 0, 1]
        self._cols_i, self._cols_j = cols[:, :2].copy(), cols[:, 2:].copy()
        self._offset = n * np.arange(R)[:, None]  # of each row of G in its buffer's flat view
        self._candidates = qp.candidates

    def solve(self, qp: QP) -> Solution:
        n, m = qp.n, qp.m
        if not same_pattern(self._candidates, qp) or self._Ct.shape[1] != n:
            self._setup(qp)
        Ct, b = self._Ct[: 2 * n + m], self._b[: 2 * n + m]
        G = Ct[2 * n :].reshape(-1)  # a view: the rows of a C-order buffer are contiguous
        G.fill(0.0)
        offset = self._offset[:m]
        G[offset + self._cols_i[qp.row_id]] = -qp.a_i
        G[offset + self._cols_j[qp.row_id]] = -qp.a_j
        self._H.reshape(-1)[self._hslots] = qp.H_blocks.reshape(-1)
        b[:n] = qp.lb
        np.negative(qp.ub, out=b[n : 2 * n])
        np.negative(qp.h, out=b[2 * n :])
        try:
            x, _, _, iters, lag, _ = self._solve_qp(self._H, -qp.f, Ct.T, b)
        except ValueError as error:
            return failed(qp, STATUS.get(str(error), Status.FAILED))
        if not np.isfinite(x).all():
            return failed(qp, iterations=int(iters[0]))
        return Solution(
            x=x,
            z=lag[2 * n :],
            z_box=lag[n : 2 * n] - lag[:n],
            status=Status.SOLVED,
            iterations=int(iters[0]),
        )

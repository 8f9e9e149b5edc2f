"""OSQP (ADMM, sparse) through its own Python API, with a fixed-pattern workspace kept across steps.

The workspace holds every candidate row: A = [G over all R candidate rows; I], l = [-inf; lb],
u = [h, inf for absent rows; ub], P the upper triangle of the block-diagonal H (3 nonzeros per
robot). Each step updates the values only (Px, Ax, q, l, u) through numpy gathers and scatters
computed once at setup, so OSQP keeps its symbolic factorisation, its rho and (with warm_start)
its previous primal and dual iterate, which stays aligned with the rows because rows never move.
It is rebuilt only when n or the candidate table changes (a different scenario).

solver_time is OSQP's info.solve_time + info.polish_time: the solve phase, excluding setup and
the update (matrix refactorisation after an update is counted in update_time, not here).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from ..problem import QP
from . import register
from .base import EPS, WARM, Backend, Option, Solution, Status, failed

# Every osqp.SolverStatus member (osqp 1.x), by name.
STATUS = {
    "OSQP_SOLVED": Status.SOLVED,
    "OSQP_SOLVED_INACCURATE": Status.INACCURATE,
    "OSQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE": Status.INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE": Status.INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE_INACCURATE": Status.INFEASIBLE,
    "OSQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "OSQP_TIME_LIMIT_REACHED": Status.MAX_ITER,
    "OSQP_NON_CVX": Status.FAILED,
    "OSQP_SIGINT": Status.FAILED,
    "OSQP_UNSOLVED": Status.FAILED,
}

_TRIU = (np.array([0, 0, 1]), np.array([0, 1, 1]))


def triu_blocks(H_blocks: np.ndarray) -> sp.csc_matrix:
    """The upper triangle of blockdiag(H_blocks) (N, 2, 2) as CSC, 3 nonzeros per robot in the
    order of `triu_values` (column 2k: row 2k; column 2k + 1: rows 2k, 2k + 1)."""
    N = H_blocks.shape[0]
    indices = (2 * np.arange(N)[:, None] + _TRIU[0]).reshape(-1)
    indptr = np.append((3 * np.arange(N)[:, None] + [0, 1]).reshape(-1), 3 * N)
    return sp.csc_matrix((triu_values(H_blocks), indices, indptr), shape=(2 * N, 2 * N))


def triu_values(H_blocks: np.ndarray) -> np.ndarray:
    """(3N,) the data of `triu_blocks`: H00, H01, H11 of each robot."""
    return H_blocks[:, _TRIU[0], _TRIU[1]].reshape(-1)


def candidate_matrix(
    candidates: np.ndarray, n: int, below: sp.spmatrix
) -> tuple[sp.csc_matrix, np.ndarray]:
    """CSC of [G over the candidate rows (R, 2) with zero values; below], and slots (R, 4): the
    position in its data of each row's 4 entries, in the order of QP.columns / QP.values.
    Explicit zeros are kept, so the pattern is the same whatever the values."""
    R = candidates.shape[0]
    cols = (2 * candidates[:, [0, 0, 1, 1]] + [0, 1, 0, 1]).reshape(-1)
    below = below.tocoo()
    rows = np.concatenate([np.repeat(np.arange(R), 4), R + below.row])
    cols = np.concatenate([cols, below.col])
    order = np.lexsort((rows, cols))
    data = np.concatenate([np.zeros(4 * R), below.data])[order]
    indptr = np.searchsorted(cols[order], np.arange(n + 1))
    A = sp.csc_matrix((data, rows[order], indptr), shape=(R + below.shape[0], n))
    slots = np.empty_like(order)
    slots[order] = np.arange(order.size)
    return A, slots[: 4 * R].reshape(R, 4)


def same_pattern(candidates: np.ndarray | None, qp: QP) -> bool:
    """Whether a workspace built for `candidates` fits qp (the builder passes the same array)."""
    if candidates is None:
        return False
    return candidates is qp.candidates or np.array_equal(candidates, qp.candidates)


@register
class OSQP(Backend):
    """OSQP 1.x, sparse ADMM. polish is off by default (OSQP's own default): polishing solves
    one extra equality-constrained system on the guessed active set, which sharpens x at
    eps = 1e-3 but costs a factorisation each step."""

    name = "osqp"
    package = "osqp"
    options = {
        "eps": EPS,
        "warm_start": WARM,
        "max_iter": Option(int, 4000, "ADMM iteration limit (OSQP's default 4000)"),
        "polish": Option(bool, False, "polish the ADMM answer on its active set"),
        "adaptive_rho": Option(
            int, 1, "rho adaptation: 0 off, 1 every adaptive_rho_interval iterations (default), "
            "2 by time, 3 by KKT error"
        ),
    }

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.reset()

    def reset(self) -> None:
        self._solver: Any = None
        self._candidates: np.ndarray | None = None

    def _osqp_settings(self) -> dict[str, Any]:
        s = self.settings
        out = {
            "verbose": False,
            "warm_starting": s["warm_start"],
            "max_iter": s["max_iter"],
            "polishing": s["polish"],
            "adaptive_rho": s["adaptive_rho"],
        }
        if s["eps"] is not None:
            out |= {"eps_abs": s["eps"], "eps_rel": s["eps"]}
        return out

    def _setup(self, qp: QP) -> None:
        import osqp

        R, n = qp.n_candidates, qp.n
        A, self._slots = candidate_matrix(qp.candidates, n, sp.identity(n, format="csc"))
        self._Ax = A.data
        self._inf = osqp.constant("OSQP_INFTY")
        self._l = np.concatenate([np.full(R, -self._inf), qp.lb])
        self._u = np.concatenate([np.full(R, self._inf), qp.ub])
        self._fill(qp)
        solver = osqp.OSQP()
        solver.setup(triu_blocks(qp.H_blocks), qp.f, A, self._l, self._u, **self._osqp_settings())
        self._status = {int(s): STATUS.get(s.name, Status.FAILED) for s in osqp.SolverStatus}
        self._solver, self._candidates = solver, qp.candidates

    def _fill(self, qp: QP) -> None:
        """Scatter qp's rows into the candidate-sized Ax, l and u buffers."""
        R = qp.n_candidates
        self._Ax[self._slots] = 0.0
        self._Ax[self._slots[qp.row_id]] = qp.values
        self._u[:R] = self._inf
        self._u[qp.row_id] = qp.h
        self._u[R:] = qp.ub
        self._l[R:] = qp.lb

    def solve(self, qp: QP) -> Solution:
        import osqp

        try:
            if self._solver is None or qp.n != self._solver.n or not same_pattern(self._candidates, qp):
                self._setup(qp)
            else:
                self._fill(qp)
                self._solver.update(
                    q=qp.f, l=self._l, u=self._u, Px=triu_values(qp.H_blocks), Ax=self._Ax
                )
            res = self._solver.solve(raise_error=False)
        except osqp.OSQPException:  # a setup or update OSQP refuses: start afresh next step
            self.reset()
            return failed(qp)
        info = res.info
        status = self._status.get(info.status_val, Status.FAILED)
        x = np.array(res.x)
        if status is Status.INFEASIBLE or not np.isfinite(x).all():
            return failed(qp, status if status is Status.INFEASIBLE else Status.FAILED, info.iter)
        R = qp.n_candidates
        y = np.array(res.y)
        return Solution(
            x=x,
            z=np.maximum(y[qp.row_id], 0.0),
            z_box=y[R:],
            status=status,
            iterations=int(info.iter),
            solver_time=float(info.solve_time + info.polish_time),
        )

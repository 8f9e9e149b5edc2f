"""Clarabel (interior point, sparse) through its own Python API.

Cone form: [G; I; -I] x + s = [h; ub; -lb], s in NonnegativeConeT(m + 2n); P the upper triangle
of H. With `update` (default) the solver is kept across steps with a window of candidate rows
in A (patterns.Window: the rows present, kept while they recur; absent rows: zero values and
b = ABSENT_B), and each step overwrites the values of P, q, A and b in place (solver.update,
which needs presolve off), so the KKT pattern and its symbolic factorisation are reused; it is
rebuilt when a row outside the window appears or the scenario changes. With update = false a
fresh solver is built each step from the present rows only. Clarabel cannot warm start (an
interior-point method starts from its own central point every time): there is no warm_start
option.

solver_time is the wall time of the solve() call itself (perf_counter_ns around it), not
Clarabel's solution.solve_time: that one is the total of its timers including the setup of the
solver's construction, which on the update path is the first construction's, a stale offset
(~60 us at N = 3) that made it exceed the wall time of the whole call. Clarabel's Python API
gives no separate solve timer, so the "own" time here includes the (small) binding overhead.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..model.problem import QP
from .base import EPS, Backend, Option, Solution, Status, by_member, failed
from .patterns import Scatter, Window, candidate_matrix, triu_blocks, triu_flat
from .registry import register

# Every clarabel.SolverStatus member (clarabel 0.11), by name.
STATUS = {
    "Unsolved": Status.FAILED,
    "Solved": Status.SOLVED,
    "PrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.INFEASIBLE,
    "AlmostSolved": Status.INACCURATE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "AlmostDualInfeasible": Status.INFEASIBLE,
    "MaxIterations": Status.MAX_ITER,
    "MaxTime": Status.MAX_ITER,
    "NumericalError": Status.FAILED,
    "InsufficientProgress": Status.FAILED,
    "CallbackTerminated": Status.FAILED,
}

# b of an absent (all-zero) candidate row: 0 <= ABSENT_B always holds. A moderate value, not
# 1e20: Clarabel's residuals are relative to ||b||, and presolve (which drops infinite rows) is
# off on the update path.
ABSENT_B = 1.0


@register
class Clarabel(Backend):
    """Clarabel 0.11 interior point; eps sets tol_gap_abs, tol_gap_rel and tol_feas."""

    name = "clarabel"
    package = "clarabel"
    options = {
        "eps": EPS,
        "max_iter": Option(
            int, 200, "interior-point iteration limit (Clarabel's default 200)", low=1
        ),
        "update": Option(
            bool, True, "keep the solver and update its data in place (False: rebuild each step)"
        ),
    }

    def reset(self) -> None:
        self._solver: Any = None
        self._window = Window()

    def _clarabel_settings(self) -> Any:
        import clarabel

        s = clarabel.DefaultSettings()
        s.verbose = False
        s.max_iter = self.settings["max_iter"]
        s.presolve_enable = not self.settings["update"]
        if self.settings["eps"] is not None:
            s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = self.settings["eps"]
        return s

    def _build(self, qp: QP, candidates: np.ndarray, rows: np.ndarray) -> Any:
        """A new solver for A = [G over `candidates`; I; -I], qp's rows placed at `rows` (the
        other candidate rows stay zero), with the buffers and index maps its updates reuse."""
        import clarabel

        n = qp.n
        eye = sp.identity(n, format="csc")
        A, self._slots = candidate_matrix(candidates, n, sp.vstack([eye, -eye]))
        R = self._slots.shape[0]
        self._Ax, self._b = A.data, np.empty(A.shape[0])
        self._b_rows, self._b_ub, self._b_lb = self._b[:R], self._b[R : R + n], self._b[R + n :]
        self._z_box = slice(R, R + n), slice(R + n, None)  # z's upper and lower box duals
        self._Px, self._triu = np.empty(3 * (n // 2)), triu_flat(n // 2)
        self._status = by_member(clarabel.SolverStatus, STATUS)
        self._scatter = Scatter(self._slots)
        self._fill(qp, rows)
        cones = [clarabel.NonnegativeConeT(A.shape[0])]
        return clarabel.DefaultSolver(
            triu_blocks(qp.H_blocks), qp.f, A, self._b, cones, self._clarabel_settings()
        )

    def _fill(self, qp: QP, rows: np.ndarray) -> None:
        """Scatter qp's rows into the Ax and b buffers at `rows` (m,) of the solver's G part.
        Their positions in Ax are kept while `rows` stays; when it changes, the absent rows
        are cleared (where there are any: m < R)."""
        if self._scatter.moved(rows) and rows.shape[0] < self._b_rows.shape[0]:
            self._Ax[self._slots] = 0.0
            self._b_rows.fill(ABSENT_B)
        self._Ax[self._scatter.at] = qp.values
        self._b_rows[rows] = qp.h
        np.copyto(self._b_ub, qp.ub)
        np.negative(qp.lb, out=self._b_lb)

    def _update(self, qp: QP) -> None:
        """The step's P (upper triangle of H, gathered into its buffer), q, A and b into the
        solver (DefaultSolver.update, the extension's own entry point: clarabel has no Python
        layer of its own)."""
        qp.H_blocks.take(self._triu, out=self._Px)
        self._solver.update(P=self._Px, q=qp.f, A=self._Ax, b=self._b)

    def _run(self, qp: QP) -> np.ndarray:
        """Solve qp (update or rebuild); the rows of the solver's G part that hold qp's rows."""
        if not self.settings["update"]:
            rows = np.arange(qp.m)
            self._solver = self._build(qp, qp.candidates[qp.row_id], rows)
        elif self._window.refresh(qp) or self._solver is None:
            rows = self._window.place
            self._solver = self._build(qp, self._window.rows, rows)
        else:
            rows = self._window.place
            self._fill(qp, rows)
            self._update(qp)
        return rows

    def solve(self, qp: QP) -> Solution:
        rows = self._run(qp)
        start = time.perf_counter_ns()
        sol = self._solver.solve()
        solve_s = (time.perf_counter_ns() - start) * 1e-9
        return self._answer(qp, sol, rows, solve_s)

    def _answer(self, qp: QP, sol: Any, rows: np.ndarray, solve_s: float) -> Solution:
        """The Solution of clarabel's solution `sol` (x and z come as lists) for qp's rows at
        `rows`; solve_s [s] the solve call's wall time."""
        status, x = self._status.get(sol.status, Status.FAILED), sol.x
        if status is Status.INFEASIBLE or not all(map(math.isfinite, x)):
            bad = status if status is Status.INFEASIBLE else Status.FAILED
            return failed(qp, bad, int(sol.iterations))
        z, (ub, lb) = np.array(sol.z), self._z_box
        return Solution(
            x=np.array(x),
            z=np.maximum(z[rows], 0.0),
            z_box=z[ub] - z[lb],
            status=status,
            iterations=int(sol.iterations),
            solver_time=solve_s,
        )

"""ProxQP (proximal augmented Lagrangian, dense) through proxsuite's own API, workspace kept.

One proxsuite.proxqp.dense.QP(n, 0, R, box_constraints=True) holds every candidate row:
C (R, n) is dense with the static pattern of the candidate rows, absent rows are zero with
u = 1e20 (proxsuite's infinity), l = -1e20. Each step scatters the present rows into C by
row_id and calls update(H, g, C, l, u, l_box, u_box), which keeps the workspace and the
preconditioner computed at init (update_preconditioner = False). It is rebuilt when n or the
candidate table changes, and after a solve that did not succeed. Warm start: WARM_START_WITH_PREVIOUS_RESULT (the previous x and z,
aligned by candidate row); otherwise NO_INITIAL_GUESS. proxsuite's default initial guess
(EQUALITY_CONSTRAINED_INITIAL_GUESS) is never used: after an update it can return a point
with z > 0 on an inactive row and still report solved (proxsuite 0.8, duality gap unchecked).

Duals: results.z has R + n entries, the candidate rows then the box, signed like OSQP's
(positive at an upper bound, negative at a lower bound): H x + g + C^T z[:R] + z[R:] = 0, so
z_box = z[R:] as it comes. solver_time is info.solve_time [us] (the solve() call, with
compute_timings on), excluding update() (info.setup_time).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..problem import QP
from . import register
from .base import EPS, WARM, Backend, Option, Solution, Status, failed
from .osqp import same_pattern

# Every proxsuite.proxqp.QPSolverOutput member (proxsuite 0.8), by name.
STATUS = {
    "PROXQP_SOLVED": Status.SOLVED,
    "PROXQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "PROXQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "PROXQP_DUAL_INFEASIBLE": Status.INFEASIBLE,
    # only with primal_infeasibility_solving (off here): the problem is infeasible
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE": Status.INFEASIBLE,
    "PROXQP_NOT_RUN": Status.FAILED,
}

INFINITY = 1e20  # proxsuite treats |bound| >= 1e20 as no bound


@register
class ProxQP(Backend):
    """ProxQP dense; eps sets eps_abs and eps_rel."""

    name = "proxqp"
    package = "proxsuite"
    options = {
        "eps": EPS,
        "warm_start": WARM,
        "max_iter": Option(int, 10000, "outer iteration limit (ProxQP's default 10000)"),
    }

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.reset()

    def reset(self) -> None:
        self._solver: Any = None
        self._candidates: np.ndarray | None = None

    def _setup(self, qp: QP) -> None:
        from proxsuite import proxqp

        R, n = qp.n_candidates, qp.n
        self._C = np.zeros((R, n))
        cols = 2 * qp.candidates[:, [0, 0, 1, 1]] + [0, 1, 0, 1]
        self._flat = np.arange(R)[:, None] * n + cols  # (R, 4) positions in C.ravel()
        self._l = np.full(R, -INFINITY)
        self._u = np.empty(R)
        self._fill(qp)
        solver = proxqp.dense.QP(n, 0, R, True)
        s, opt = solver.settings, self.settings
        s.verbose = False
        s.compute_timings = True
        s.max_iter = opt["max_iter"]
        s.check_duality_gap = True
        if opt["eps"] is not None:
            s.eps_abs = s.eps_rel = opt["eps"]
            s.eps_duality_gap_abs = s.eps_duality_gap_rel = opt["eps"]
        guess = proxqp.InitialGuess
        s.initial_guess = (
            guess.WARM_START_WITH_PREVIOUS_RESULT if opt["warm_start"] else guess.NO_INITIAL_GUESS
        )
        solver.init(qp.H, qp.f, None, None, self._C, self._l, self._u, qp.lb, qp.ub)
        self._solver, self._candidates = solver, qp.candidates

    def _fill(self, qp: QP) -> None:
        """Scatter qp's rows into the candidate-sized C and u buffers."""
        C = self._C.reshape(-1)
        C[self._flat] = 0.0
        C[self._flat[qp.row_id]] = qp.values
        self._u.fill(INFINITY)
        self._u[qp.row_id] = qp.h

    def solve(self, qp: QP) -> Solution:
        if self._solver is None or self._C.shape[1] != qp.n or not same_pattern(
            self._candidates, qp
        ):
            self._setup(qp)
        else:
            self._fill(qp)
            self._solver.update(
                H=qp.H, g=qp.f, C=self._C, l=self._l, u=self._u, l_box=qp.lb, u_box=qp.ub
            )
        self._solver.solve()
        res = self._solver.results
        info = res.info
        status = STATUS.get(info.status.name, Status.FAILED)
        x = np.array(res.x)
        if status not in (Status.SOLVED, Status.INACCURATE):
            self.reset()  # a warm start from a diverged iterate misleads the next solve
        if status is Status.INFEASIBLE or not np.isfinite(x).all():
            bad = status if status is Status.INFEASIBLE else Status.FAILED
            return failed(qp, bad, int(info.iter))
        z = np.array(res.z)
        R = qp.n_candidates
        return Solution(
            x=x,
            z=np.maximum(z[qp.row_id], 0.0),
            z_box=z[R:],
            status=status,
            iterations=int(info.iter),
            solver_time=float(info.solve_time) * 1e-6,
        )

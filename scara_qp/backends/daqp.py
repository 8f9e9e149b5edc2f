"""DAQP (dual active set, dense) through its own workspace API, daqp.Model, kept across steps.

The workspace holds the box as DAQP's simple bounds (the first n entries of bupper/blower) and
every candidate row of G as a dense row of A (R, n); an absent row keeps its last values with
bupper = DAQP_INF, which DAQP never activates. Each step writes the present rows' 4 nonzeros, h
and the blocks of H into those buffers through flat indices computed at setup, then calls
Model.update and Model.solve. With warm_start, update leaves `sense` alone, so DAQP starts from
the previous step's working set (rows never move, so the indices stay valid; a row culled since
drops out, its bound now infinite); without it, sense is reset to all-inactive and every solve
starts cold. Rebuilt only when n or the candidate table
changes.

Multipliers: DAQP's lam (n + R,) satisfies H x + f + [I; A]^T lam = 0 with lam > 0 at an upper
bound and lam < 0 at a lower one, so z_box = lam[:n] (= z_ub - z_lb) and z = lam[n:][row_id].

solver_time is DAQP's info["solve_time"] + info["setup_time"] (0 after the first step); the
work of Model.update (the LDP transform, a Cholesky of H) is not timed by DAQP.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..problem import QP
from . import register
from .base import EPS, WARM, Backend, Option, Solution, Status, failed
from .patterns import block_slots, same_pattern

DAQP_INF = 1e30  # DAQP treats bounds at or beyond this as absent

# Every DAQP exit flag (daqp 0.11, api.h DAQP_EXIT_*).
STATUS = {
    1: Status.SOLVED,  # optimal
    2: Status.INACCURATE,  # soft optimal: soft constraints relaxed (none are soft here)
    -1: Status.INFEASIBLE,
    -2: Status.FAILED,  # cycling
    -3: Status.INFEASIBLE,  # unbounded (dual infeasible)
    -4: Status.MAX_ITER,
    -5: Status.FAILED,  # nonconvex: H could not be factored
    -6: Status.FAILED,  # overdetermined initial working set
    -7: Status.MAX_ITER,  # time limit
    -8: Status.FAILED,  # unsupported problem combination
}


def daqp_settings(eps: float | None, max_iter: int | None) -> dict[str, Any]:
    """DAQP settings for one accuracy knob (qpbenchmark's translation: primal_tol, dual_tol)."""
    out: dict[str, Any] = {}
    if eps is not None:
        out |= {"primal_tol": eps, "dual_tol": eps}
    if max_iter is not None:
        out["iter_limit"] = max_iter
    return out


@register
class DAQP(Backend):
    """DAQP 0.11 dual active set on dense data; eps sets primal_tol and dual_tol."""

    name = "daqp"
    package = "daqp"
    options = {
        "eps": EPS,
        "warm_start": WARM,
        "max_iter": Option(int, None, "active-set iteration limit (None: DAQP's 10000)"),
    }

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.reset()

    def reset(self) -> None:
        self._model: Any = None
        self._candidates: np.ndarray | None = None

    def _setup(self, qp: QP) -> int:
        import daqp

        n, R = qp.n, qp.n_candidates
        slots = n * np.arange(R)[:, None] + 2 * qp.candidates[:, [0, 0, 1, 1]] + [0, 1, 0, 1]
        self._slots_i, self._slots_j = slots[:, :2].copy(), slots[:, 2:].copy()  # into A.flat
        self._hslots = block_slots(n // 2)
        self._H = np.zeros((n, n))
        self._A = np.zeros((R, n))
        self._bu = np.full(n + R, DAQP_INF)
        self._bl = np.full(n + R, -DAQP_INF)
        self._cold = np.zeros(n + R, dtype=np.int32)
        self._fill(qp)
        model = daqp.Model()
        model.settings = daqp_settings(self.settings["eps"], self.settings["max_iter"])
        flag, _ = model.setup(self._H, qp.f, self._A, self._bu, self._bl, self._cold)
        self._model, self._candidates = model, qp.candidates
        return flag

    def _fill(self, qp: QP) -> None:
        """Scatter qp into the H, A and bound buffers (absent rows: bupper = DAQP_INF)."""
        n, A = qp.n, self._A.reshape(-1)
        self._H.reshape(-1)[self._hslots] = qp.H_blocks.reshape(-1)
        rows = self._bu[n:]
        if qp.m == qp.n_candidates:  # nothing culled: row_id is the identity
            A[self._slots_i], A[self._slots_j] = qp.a_i, qp.a_j
            rows[:] = qp.h
        else:
            A[self._slots_i[qp.row_id]], A[self._slots_j[qp.row_id]] = qp.a_i, qp.a_j
            rows.fill(DAQP_INF)
            rows[qp.row_id] = qp.h
        self._bu[:n] = qp.ub
        self._bl[:n] = qp.lb

    def solve(self, qp: QP) -> Solution:
        if not same_pattern(self._candidates, qp) or qp.n != self._H.shape[0]:
            flag = self._setup(qp)
        else:
            self._fill(qp)
            sense = None if self.settings["warm_start"] else self._cold
            flag = self._model.update(
                H=self._H, f=qp.f, A=self._A, bupper=self._bu, blower=self._bl, sense=sense
            )
        if flag < 0:  # setup or update refused (e.g. H not positive definite): start afresh
            self.reset()
            return failed(qp, STATUS.get(flag, Status.FAILED))
        x, _, flag, info = self._model.solve()
        status = STATUS.get(flag, Status.FAILED)
        iterations = int(info["iterations"])
        if flag < 0 or not np.isfinite(x).all():
            return failed(qp, status if flag < 0 else Status.FAILED, iterations)
        lam, n = info["lam"], qp.n
        z = lam[n:] if qp.m == qp.n_candidates else lam[n:][qp.row_id]
        return Solution(
            x=x,
            z=z,
            z_box=lam[:n],
            status=status,
            iterations=iterations,
            solver_time=float(info["solve_time"] + info["setup_time"]),
        )

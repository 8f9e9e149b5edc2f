"""DAQP (dual active set, dense) on the rows present this step, warm started by row id.

Each step hands DAQP the box as simple bounds (the first n entries of bupper/blower) and only the
barrier rows the builder kept (m, usually far fewer than the candidate rows), as dense H and G.
With warm_start, the previous step's multipliers, mapped to this step's rows through the stable
row ids, seed DAQP's working set (dual_start): a row culled since drops out, a row new this step
starts inactive. A fixed workspace over all candidate rows was measured slower: DAQP's
Model.update refactors every candidate row each step (31x slower at N = 32, bench/).

Multipliers: DAQP's lam (n + m,) satisfies H x + f + [I; G]^T lam = 0 with lam > 0 at an upper
bound and lam < 0 at a lower one, so z_box = lam[:n] (= z_ub - z_lb) and z = lam[n:].

solver_time is DAQP's info["solve_time"] + info["setup_time"] (its setup includes the LDP
transform of the rows).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..problem import QP
from . import register
from .base import EPS, WARM, Backend, Option, Solution, Status, failed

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
        "max_iter": Option(int, None, "active-set iteration limit (None: DAQP's 10000)", low=1),
    }

    def reset(self) -> None:
        self._lam_rows: np.ndarray | None = None  # (R,) last multipliers by candidate row id
        self._lam_box = np.zeros(0)
        self._kwargs = daqp_settings(self.settings["eps"], self.settings["max_iter"])
        self._bu = self._bl = self._start = np.zeros(0)  # (n + R,) buffers, views passed

    def _buffers(self, qp: QP) -> None:
        """Bound buffers for n + R entries: the box first (constant), the rows after."""
        n, size = qp.n, qp.n + qp.n_candidates
        self._bu, self._bl, self._start = np.empty(size), np.full(size, -DAQP_INF), np.empty(size)
        self._bu[:n], self._bl[:n] = qp.ub, qp.lb
        self._lam_rows, self._lam_box = None, np.zeros(0)

    def solve(self, qp: QP) -> Solution:
        import daqp

        n, m = qp.n, qp.m
        if self._bu.shape[0] != n + qp.n_candidates:
            self._buffers(qp)
        bu, bl = self._bu[: n + m], self._bl[: n + m]
        bu[n:] = qp.h
        kwargs = self._kwargs
        warm = self.settings["warm_start"] and self._lam_rows is not None
        if warm:
            start = self._start[: n + m]
            start[:n], start[n:] = self._lam_box, self._lam_rows[qp.row_id]
            kwargs = kwargs | {"dual_start": start}
        x, _, flag, info = daqp.solve(qp.H, qp.f, qp.G, bu, bl, **kwargs)
        status = STATUS.get(flag, Status.FAILED)
        iterations = int(info["iterations"])
        if flag < 0:  # (a non-finite x with a success flag is caught by the simulator)
            self.reset()
            return failed(qp, status, iterations)
        lam = info["lam"]
        if self.settings["warm_start"]:
            if self._lam_rows is None:
                self._lam_rows = np.zeros(qp.n_candidates)
            else:
                self._lam_rows.fill(0.0)
            self._lam_rows[qp.row_id] = lam[n:]
            self._lam_box = lam[:n]
        return Solution(
            x=x,
            z=lam[n:],
            z_box=lam[:n],
            status=status,
            iterations=iterations,
            solver_time=float(info["solve_time"] + info["setup_time"]),
        )

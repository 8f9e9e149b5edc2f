"""Prototypes of proposed package changes, measured next to the package's own backends.

DAQPPresentRows: the package's DAQP backend keeps every *candidate* row (R of them) in a dense
workspace and calls Model.update each step, which recomputes DAQP's LDP transform of all R rows
(O(R n^2), untimed by DAQP). This prototype hands DAQP only the rows present this step (m << R
once the builder culls) with a fresh daqp.solve, warm-started from the previous step's
multipliers mapped by the stable row ids (dual_start): the working set carries over without a
candidate-sized workspace. Not registered: bench-only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scara_qp.backends.base import Backend, Solution, Status, failed
from scara_qp.backends.daqp import DAQP_INF, STATUS
from scara_qp.problem import QP


class DAQPPresentRows(Backend):
    """DAQP on the present rows only, dual warm start by row id (see the module docstring)."""

    name = "daqp-present-rows"
    package = "daqp"
    options = {}

    def reset(self) -> None:
        self._lam_rows: np.ndarray | None = None  # (R,) by candidate row id
        self._lam_box: np.ndarray | None = None

    def solve(self, qp: QP) -> Solution:
        import daqp

        n, m = qp.n, qp.m
        bu = np.concatenate([qp.ub, qp.h])
        bl = np.concatenate([qp.lb, np.full(m, -DAQP_INF)])
        kwargs: dict[str, Any] = {}
        warm = self._lam_rows is not None and self._lam_rows.shape[0] == qp.n_candidates
        if warm and self._lam_box is not None and self._lam_box.shape[0] == n:
            kwargs["dual_start"] = np.concatenate([self._lam_box, self._lam_rows[qp.row_id]])
        x, _, flag, info = daqp.solve(qp.H, qp.f, qp.G, bu, bl, **kwargs)
        status = STATUS.get(flag, Status.FAILED)
        if flag < 0 or not np.isfinite(x).all():
            self.reset()
            return failed(qp, status if flag < 0 else Status.FAILED, int(info["iterations"]))
        lam = info["lam"]
        if not warm:
            self._lam_rows = np.zeros(qp.n_candidates)
        self._lam_rows.fill(0.0)
        self._lam_rows[qp.row_id] = lam[n:]
        self._lam_box = lam[:n].copy()
        return Solution(
            x=x,
            z=lam[n:],
            z_box=lam[:n],
            status=status,
            iterations=int(info["iterations"]),
            solver_time=float(info["solve_time"] + info["setup_time"]),
        )


PROTOTYPES = {DAQPPresentRows.name: DAQPPresentRows}

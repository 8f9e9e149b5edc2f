"""cold-daqp: DAQP called afresh every step through its Python API (no workspace, no warm
start), the way a first integration of a new solver usually looks."""

from __future__ import annotations

import daqp
import numpy as np

from scara_qp import QP, Backend, Option, Solution, Status

INF = 1e30  # DAQP's "no bound"


class ColdDAQP(Backend):
    """DAQP's Python API called cold each step (an example plugin backend)."""

    name = "cold-daqp"
    package = "daqp"  # the distribution that solves its QPs: the reference solve avoids it
    options = {"eps": Option(float, 1e-12, "DAQP's primal tolerance", positive=True)}

    def solve(self, qp: QP) -> Solution:
        upper = np.concatenate([qp.ub, qp.h])
        lower = np.concatenate([qp.lb, np.full(qp.m, -INF)])
        sense = np.zeros(qp.n + qp.m, dtype=np.int32)
        x, _, flag, info = daqp.solve(
            qp.H, qp.f, qp.G, upper, lower, sense, primal_tol=self.settings["eps"]
        )
        if flag != 1:  # 1: optimal; infeasible, iteration limits and errors are all failures
            return Solution(np.zeros(qp.n), np.zeros(qp.m), np.zeros(qp.n), Status.FAILED)
        lam = info["lam"]  # bounds first, then rows, signed as z_ub - z_lb
        return Solution(x, lam[qp.n :], lam[: qp.n], Status.SOLVED, int(info["iterations"]))

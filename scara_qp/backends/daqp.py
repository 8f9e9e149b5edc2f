"""DAQP (dual active set, dense) on the rows present this step, warm started by row id.

Each step hands DAQP the box as simple bounds (the first n entries of bupper/blower) and only the
barrier rows the builder kept (m, usually far fewer than the candidate rows), as dense H and G.
With warm_start, the previous step's multipliers, mapped to this step's rows through the stable
row ids, seed DAQP's working set through its sense argument (the bits daqp.solve's dual_start
would set, without its per-call copies): a row culled since drops out, a row new this step starts
inactive. H, G and the bounds go into buffers kept between steps, written by one compiled call.
A fixed workspace over all candidate rows was measured slower: DAQP's Model.update
refactors every candidate row each step (31x slower at N = 32, bench/).

Multipliers: DAQP's lam (n + m,) satisfies H x + f + [I; G]^T lam = 0 with lam > 0 at an upper
bound and lam < 0 at a lower one, so z_box = lam[:n] (= z_ub - z_lb) and z = lam[n:].

solver_time is DAQP's info["solve_time"] + info["setup_time"] (its setup includes the LDP
transform of the rows).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..jit import njit
from ..problem import QP
from . import daqp_capi, register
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
        "c_api": Option(
            bool,
            True,
            "call DAQP's C function on kept buffers through ctypes (daqp 0.11; same answers, "
            "3 us less per call); false, or another daqp: daqp.solve",
        ),
    }

    def reset(self) -> None:
        eps, max_iter = self.settings["eps"], self.settings["max_iter"]
        self._kwargs = daqp_settings(eps, max_iter)
        self._api = daqp_capi.load() if self.settings["c_api"] else None
        self._direct: daqp_capi.Direct | None = None
        self._candidates = -1  # R the buffers were made for
        self._prev_ids = np.zeros(0, dtype=np.int64)  # (m,) last step's row ids
        self._prev_lam = np.zeros(0)  # (n + m,) last step's multipliers, box first

    @property
    def path(self) -> str:
        """How DAQP is called: "c_api" or "daqp.solve"."""
        return "c_api" if self._api is not None else "daqp.solve"

    def _buffers(self, qp: QP) -> None:
        """Kept inputs: H (n, n), f (n,), G storage for up to R rows, bounds and sense for n + R
        entries (the box first, constant), and the multipliers by candidate row id (R,), kept
        zero between steps. `_views[m]` holds the (G, bupper, blower, sense) views of m rows."""
        n, R = qp.n, qp.n_candidates
        self._H, self._f, self._G = np.empty((n, n)), np.empty(n), np.empty(R * n)
        self._bu, self._bl = np.empty(n + R), np.full(n + R, -DAQP_INF)
        self._bu[:n], self._bl[:n] = qp.ub, qp.lb
        self._sense, self._lam_rows = np.zeros(n + R, dtype=np.intc), np.zeros(R)
        self._views: dict[int, tuple[np.ndarray, ...]] = {}
        self._candidates, self._prev_ids, self._prev_lam = R, np.zeros(0, np.int64), np.zeros(0)
        if self._api is not None:
            settings = self._api.settings(self.settings["eps"], self.settings["max_iter"])
            kept = (self._H, self._f, self._G, self._bu, self._bl, self._sense)
            self._direct = self._api.direct(settings, *kept)

    def _views_for(self, n: int, m: int) -> tuple[np.ndarray, ...]:
        views = (self._G[: m * n].reshape(m, n), self._bu[: n + m], self._bl[: n + m])
        self._views[m] = views + (self._sense[: n + m],)
        return self._views[m]

    def prepare(self, qp: QP) -> tuple[np.ndarray, ...]:
        """daqp.solve's positional arguments (H, f, A, bupper, blower, sense) for qp, written into
        the kept buffers (valid until the next call) with the warm start in sense."""
        n, m = qp.n, qp.m
        if self._candidates != qp.n_candidates or self._H.shape[0] != n:
            self._buffers(qp)
        G, bu, bl, sense = self._views.get(m) or self._views_for(n, m)
        warm = self.settings["warm_start"]
        _inputs(qp.H_blocks, qp.f, qp.values, qp.columns, qp.h, qp.row_id, warm, self._prev_ids,
                self._prev_lam, self._lam_rows, self._H, self._f, G, bu, sense)  # fmt: skip
        return self._H, self._f, G, bu, bl, sense

    def solve(self, qp: QP) -> Solution:
        args = self.prepare(qp)
        if self._direct is not None:
            x, lam, flag, iterations, own = self._direct.solve(qp.m)
        else:
            import daqp

            x, _, flag, info = daqp.solve(*args, **self._kwargs)
            lam, iterations = info["lam"], info["iterations"]
            own = info["solve_time"] + info["setup_time"]
        status = STATUS.get(flag, Status.FAILED)
        if flag < 0:  # (a non-finite x with a success flag is caught by the simulator)
            self._prev_ids, self._prev_lam = self._prev_ids[:0], self._prev_lam[:0]
            return failed(qp, status, iterations)
        self._prev_ids, self._prev_lam, n = qp.row_id, lam, qp.n
        return Solution(x, lam[n:], lam[:n], status, iterations, own)


@njit
def _inputs(Hb, f_in, values, columns, h, row_id, warm, prev_ids, prev_lam, lam_rows, H, f, G, bu,
            sense):  # fmt: skip
    """Write DAQP's inputs for this step: dense H from its blocks, f, G (m, n) from the row pieces,
    the rows' upper bounds after the box, and sense: the working set the previous multipliers
    imply (what daqp.solve's dual_start does: active where |lam| > 1e-12, lower if negative),
    mapped to this step's rows by row id; a row new this step starts inactive."""
    n, m = H.shape[0], h.shape[0]
    f[:] = f_in
    H[:, :] = 0.0
    for i in range(Hb.shape[0]):
        for a in range(2):
            for b in range(2):
                H[2 * i + a, 2 * i + b] = Hb[i, a, b]
    G[:, :] = 0.0
    for r in range(m):
        bu[n + r] = h[r]
        for c in range(4):
            G[r, columns[r, c]] = values[r, c]
    sense[:] = 0
    if not warm or prev_lam.shape[0] == 0:
        return
    for r in range(prev_ids.shape[0]):
        lam_rows[prev_ids[r]] = prev_lam[n + r]
    for i in range(n):
        sense[i] = _active(prev_lam[i])
    for r in range(m):
        sense[n + r] = _active(lam_rows[row_id[r]])
    for r in range(prev_ids.shape[0]):
        lam_rows[prev_ids[r]] = 0.0


@njit
def _active(lam):
    """DAQP's sense bits for a multiplier: ACTIVE (1) if > 0, ACTIVE + LOWER (3) if < 0."""
    return 1 if lam > 1e-12 else (3 if lam < -1e-12 else 0)

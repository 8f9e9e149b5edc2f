"""DAQP (dual active set, dense) on the rows present this step, warm started by row id.

Each step hands DAQP only the barrier rows the builder kept (m, usually far fewer than the
candidate rows). DAQP factors its Hessian densely in its setup, O(n^3), which dominates at large N
(its setup took 5.6 ms of a 6.5 ms step at grid-128), though H is block diagonal. So by default
(structured) the QP goes to DAQP in the variables y = R x, R = blockdiag(R_i) with H_i = R_i^T R_i
the Cholesky factor of each robot's 2 x 2 block: then H = I, which DAQP recognises as diagonal, f
becomes R^-T f, every row keeps its 4 nonzeros, and of each robot's box the second joint's bound
stays a simple bound (r11 lb <= y_i1 <= r11 ub) while the first joint's becomes a general row (x_i0
= y_i0 / r00 - r01 / (r00 r11) y_i1). The answer is mapped back: x = R^-1 y, the same multipliers
for the same constraints (a simple bound's scaled by r11). A step whose blocks are not positive
definite (regularization 0 with a straight elbow) goes dense, as does every step with
structured=false: dense H, the box as n simple bounds.

With warm_start, the previous step's multipliers, mapped to this step's rows through the stable
row ids, seed DAQP's working set through its sense argument (the bits daqp.solve's dual_start
would set from them): a row culled since drops out, a row new this step starts inactive. All
inputs go into buffers kept between steps, written by one compiled call. With c_api (default)
DAQP's C function is called on them directly (daqp_capi), else daqp.solve. A fixed workspace over
all candidate rows was measured slower: DAQP's Model.update refactors every candidate row each
step (31x slower at N = 32, bench/).

Multipliers: DAQP's lam satisfies H x + f + A^T lam = 0 over its constraints (simple bounds
first) with lam > 0 at an upper bound and lam < 0 at a lower one, so z_box (= z_ub - z_lb) and z
are read off it. solver_time is DAQP's solve_time + setup_time (setup includes the LDP
transform of the rows).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.jit import njit
from ..core.native import call_ppp
from ..model.problem import QP
from . import daqp_capi
from .base import CODES, EPS, FAILED, WARM, Backend, Option, Solution, Status, failed
from .registry import register

DAQP_INF = 1e30  # DAQP treats bounds at or beyond this as absent
_COLD = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))  # no warm start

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
FLAG_CODES = np.array([CODES.index(STATUS.get(flag, Status.FAILED)) for flag in range(-8, 3)])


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
    """DAQP 0.11 dual active set on dense data (the structured form by default); eps sets
    primal_tol and dual_tol."""

    name = "daqp"
    package = "daqp"
    options = {
        "eps": EPS,
        "warm_start": WARM,
        "max_iter": Option(int, None, "active-set iteration limit (None: DAQP's 10000)", low=1),
        "structured": Option(
            bool,
            True,
            "solve in y = R x, R the per-robot Cholesky factor of H, so DAQP's Hessian is the "
            "identity (no dense n^3 factorisation); false: dense H",
        ),
        "c_api": Option(
            bool,
            True,
            "call DAQP's C function on kept buffers through ctypes (daqp 0.11; same answers, "
            "about 1 us less per call at N = 3); false, or another daqp: daqp.solve",
        ),
    }

    def reset(self) -> None:
        self._kwargs = daqp_settings(self.settings["eps"], self.settings["max_iter"])
        self._api = daqp_capi.load() if self.settings["c_api"] else None
        self._candidates = -1  # R the buffers were made for
        self._forget()

    def _forget(self) -> None:
        """Drop the warm start: the last step's row ids (m,), z (m,) and z_box (n,)."""
        self._prev = _COLD

    @property
    def path(self) -> str:
        """How DAQP is called: "c_api" or "daqp.solve"."""
        return "c_api" if self._api is not None else "daqp.solve"

    def _buffers(self, n: int, R: int) -> None:
        """Kept inputs for n variables and up to R rows, in one float buffer (one argument of
        the compiled call, see _split): dense H, f (n,), A storage for N + R rows, bounds for
        n + R constraints, the factors (N, 3) r00, r01, r11, z by candidate row id (R,) kept
        zero between steps; sense (n + R,); I, the Hessian of the structured form; with c_api
        one DAQP problem per form. `_views` caches daqp.solve's arguments per (form, m)."""
        N = n // 2
        self._kept = np.zeros(n * n + n + (N + R) * n + 2 * (n + R) + 3 * N + R)
        self._dense, self._f, self._A, self._bu, self._bl, self._fac, _ = _split(self._kept, N, R)
        self._bl[n:] = -DAQP_INF
        self._eye, self._sense = np.eye(n), np.zeros(n + R, dtype=np.intc)
        self._views: dict[tuple[bool, int], tuple[np.ndarray, ...]] = {}
        self._candidates, self._direct = R, {}
        self._forget()
        if self._api is not None:
            settings = self._api.settings(self._kwargs)
            for structured, H, ms in ((True, self._eye, N), (False, self._dense, n)):
                kept = (H, self._f, self._A, self._bu, self._bl, self._sense)
                self._direct[structured] = self._api.direct(settings, ms, *kept)

    def _write(self, qp: QP) -> bool:
        """Write this step's inputs into the kept buffers; whether it is in the structured form."""
        if self._candidates != qp.n_candidates or self._f.shape[0] != qp.n:
            self._buffers(qp.n, qp.n_candidates)
        ids, z, z_box = self._prev if self.settings["warm_start"] else _COLD
        return _inputs(self.settings["structured"], qp.H_blocks, qp.f, qp.values, qp.columns,
                       qp.h, qp.row_id, qp.lb, qp.ub, ids, z, z_box, self._kept,
                       self._sense)  # fmt: skip

    def prepare(self, qp: QP) -> tuple[bool, tuple[np.ndarray, ...]]:
        """Whether this step is in the structured form, and daqp.solve's positional arguments
        (H, f, A, bupper, blower, sense) for qp, written into the kept buffers (valid until the
        next call) with the warm start in sense."""
        structured = self._write(qp)
        return structured, self._arguments(structured, qp.n, qp.m)

    def _arguments(self, structured: bool, n: int, m: int) -> tuple[np.ndarray, ...]:
        key = (structured, m)
        if key not in self._views:
            rows = m + (n // 2 if structured else 0)  # general rows: (joint-0 box rows,) barrier
            H = self._eye if structured else self._dense
            A, end = self._A[: rows * n].reshape(rows, n), n + m
            self._views[key] = (H, self._f, A, self._bu[:end], self._bl[:end], self._sense[:end])
        return self._views[key]

    def solve(self, qp: QP) -> Solution:
        n, m = qp.n, qp.m
        structured = self._write(qp)
        if self._api is not None:
            direct = self._direct[structured]
            flag, iterations, own = direct.solve(n + m)
            y, lam = direct.x, direct.lam
        else:
            import daqp

            args = self._arguments(structured, n, m)
            y, _, flag, info = daqp.solve(*args, **self._kwargs)
            lam, iterations = info["lam"], info["iterations"]
            own = info["solve_time"] + info["setup_time"]
        status = STATUS.get(flag, Status.FAILED)
        if flag < 0:  # (a non-finite x with a success flag is caught by the simulator)
            self._forget()
            return failed(qp, status, iterations)
        x, z, z_box = np.empty(n), np.empty(m), np.empty(n)
        _recover(structured, self._fac, y, lam, x, z, z_box)
        self._prev = (qp.row_id, z, z_box)
        return Solution(x, z, z_box, status, iterations, own)


    def compiled(self, n: int, R: int) -> tuple | None:
        """solve_compiled's state for n variables and R candidate rows (kept buffers, both
        problems and the warm start), or None where DAQP is not called through its C API."""
        if self._api is None:
            return None
        self._buffers(n, R)
        forms = tuple(self._direct[s].kernel_arrays() for s in (True, False))
        flags = (0, 0, self.settings["warm_start"], self.settings["structured"], self._api.address)
        prev = np.zeros(R, dtype=np.int64), np.zeros(R), np.zeros(n)
        return np.array(flags, dtype=np.int64), self._kept, self._sense, forms, *prev


@njit
def solve_compiled(Hb, f, values, columns, h, row_id, lb, ub, state, x, z, z_box):
    """DAQP.solve for compiled code: the same inputs, call and answer as the C API path of
    DAQP.solve, into x (n,), z (m,), z_box (n,). state is DAQP.compiled's: flags (have a warm
    start, its rows, warm_start, structured, the address of daqp_quadprog), the kept buffer and
    sense, both problems' arrays, the warm start by row. Returns (status code, iterations, solver
    time [s], nan after a failure as failed() gives)."""
    flags, kept, sense, forms, ids, zs, zbs = state
    n, m = f.shape[0], h.shape[0]
    k = flags[1] if flags[0] and flags[2] else 0
    zb_prev = zbs if flags[0] and flags[2] else zbs[:0]
    structured = _inputs(flags[3] != 0, Hb, f, values, columns, h, row_id, lb, ub, ids[:k],
                         zs[:k], zb_prev, kept, sense)  # fmt: skip
    problem, result, result_ints, y, lam, settings = forms[0 if structured else 1]
    problem[1] = n + m
    call_ppp(flags[4], result.ctypes.data, problem.ctypes.data, settings.ctypes.data)
    flag, iterations = result_ints[daqp_capi.EXITFLAG], result_ints[daqp_capi.ITER]
    own = result[daqp_capi.SOLVE_TIME] + result[daqp_capi.SETUP_TIME]
    code = FLAG_CODES[flag + 8] if -8 <= flag <= 2 else FAILED
    if flag < 0:
        flags[0] = 0
        x[:], z[:], z_box[:] = 0.0, 0.0, 0.0
        return code, iterations, np.nan
    fac = _split(kept, n // 2, sense.shape[0] - n)[5]
    _recover(structured, fac, y, lam, x, z, z_box)
    flags[0], flags[1] = 1, m
    ids[:m], zs[:m], zbs[:] = row_id, z, z_box
    return code, iterations, own


@njit
def _factor(Hb, fac):
    """fac (N, 3) = r00, r01, r11 of each block's Cholesky factor [[r00, r01], [0, r11]]; False
    if a block is not (numerically) positive definite."""
    for i in range(Hb.shape[0]):
        a, b, d = Hb[i, 0, 0], Hb[i, 0, 1], Hb[i, 1, 1]
        if not (a > 0.0 and a * d - b * b > 1e-14 * (a * a + d * d)):
            return False
        r00 = np.sqrt(a)
        r01 = b / r00
        fac[i, 0], fac[i, 1], fac[i, 2] = r00, r01, np.sqrt(d - r01 * r01)
    return True


@njit
def _split(kept, N, R):
    """The views of the kept buffer: dense H (n, n), f (n,), A ((N + R) n,), bupper and blower
    (n + R,), factors (N, 3), z by row id (R,)."""
    n = 2 * N
    sizes = (n * n, n, (N + R) * n, n + R, n + R, 3 * N, R)
    ends = np.cumsum(np.array(sizes))
    H, f, A = kept[: ends[0]].reshape(n, n), kept[ends[0] : ends[1]], kept[ends[1] : ends[2]]
    bu, bl = kept[ends[2] : ends[3]], kept[ends[3] : ends[4]]
    return H, f, A, bu, bl, kept[ends[4] : ends[5]].reshape(N, 3), kept[ends[5] : ends[6]]


@njit
def _inputs(structured, Hb, f_in, values, columns, h, row_id, lb, ub, ids, z, z_box, kept,
            sense):  # fmt: skip
    """Write DAQP's inputs for this step into the kept buffer (see _split; A flat, row-major
    (rows, n); bounds and sense over all constraints, simple bounds first), structured if asked
    and every block is positive definite, else dense (see the module docstring); returns which.
    sense is the working set the previous step's multipliers imply (what daqp.solve's
    dual_start does: active where |lam| > 1e-12, lower if negative), rows mapped by id; a new
    row starts inactive."""
    N, m = Hb.shape[0], h.shape[0]
    n = 2 * N
    H, f, A, bu, bl, fac, z_rows = _split(kept, N, sense.shape[0] - n)
    structured = structured and _factor(Hb, fac)
    rows = m + (N if structured else 0)
    A[: rows * n] = 0.0
    if structured:  # variables: y_i1 (the simple bounds) for every robot, then y_i0
        for i in range(N):
            r00, r01, r11 = fac[i, 0], fac[i, 1], fac[i, 2]
            g0 = f_in[2 * i] / r00
            f[i], f[N + i] = (f_in[2 * i + 1] - r01 * g0) / r11, g0
            bu[i], bl[i] = r11 * ub[2 * i + 1], r11 * lb[2 * i + 1]
            bu[N + i], bl[N + i] = ub[2 * i], lb[2 * i]
            A[i * n + N + i], A[i * n + i] = 1.0 / r00, -r01 / (r00 * r11)
        for r in range(m):
            row = (N + r) * n
            for half in range(2):
                k = columns[r, 2 * half] // 2
                a0, a1 = values[r, 2 * half], values[r, 2 * half + 1]
                r00, r01, r11 = fac[k, 0], fac[k, 1], fac[k, 2]
                A[row + N + k] += a0 / r00
                A[row + k] += (a1 - a0 * r01 / r00) / r11
    else:  # dense H, the box as n simple bounds, the rows as they are
        f[:] = f_in
        H[:, :] = 0.0
        for i in range(N):
            for a in range(2):
                for b in range(2):
                    H[2 * i + a, 2 * i + b] = Hb[i, a, b]
        bu[:n], bl[:n] = ub, lb
        for r in range(m):
            for c in range(4):
                A[r * n + columns[r, c]] = values[r, c]
    bu[n : n + m] = h
    sense[: n + m] = 0
    if z_box.shape[0] == 0:
        return structured
    for i in range(N):  # the box: (structured) simple bound on joint 1, row for joint 0
        first, second = (N + i, i) if structured else (2 * i, 2 * i + 1)
        sense[first], sense[second] = _active(z_box[2 * i]), _active(z_box[2 * i + 1])
    for r in range(ids.shape[0]):
        z_rows[ids[r]] = z[r]
    for r in range(m):
        sense[n + r] = _active(z_rows[row_id[r]])
    for r in range(ids.shape[0]):
        z_rows[ids[r]] = 0.0
    return structured


@njit
def _recover(structured, fac, y, lam, x, z, z_box):
    """x (n,), z (m,), z_box (n,) from DAQP's y (n,) and lam (n + m,); see the module docstring."""
    N, n = fac.shape[0], y.shape[0]
    for r in range(z.shape[0]):
        z[r] = lam[n + r]
    if not structured:
        x[:] = y
        z_box[:] = lam[:n]
        return
    for i in range(N):
        r00, r01, r11 = fac[i, 0], fac[i, 1], fac[i, 2]
        x[2 * i + 1] = y[i] / r11
        x[2 * i] = (y[N + i] - r01 * x[2 * i + 1]) / r00
        z_box[2 * i], z_box[2 * i + 1] = lam[N + i], r11 * lam[i]


@njit
def _active(lam):
    """DAQP's sense bits for a multiplier: ACTIVE (1) if > 0, ACTIVE + LOWER (3) if < 0."""
    return 1 if lam > 1e-12 else (3 if lam < -1e-12 else 0)

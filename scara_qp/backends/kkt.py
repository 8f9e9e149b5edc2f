"""KKT residuals of a returned solution, the same for every backend (qpbenchmark's definitions),
computed from the QP's row pieces by compiled kernels (they run every step of every run)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.jit import njit
from ..model.problem import QP


@dataclass(frozen=True)
class Residuals:
    """primal: max((G x - h)+, box excess); dual: ||H x + f + G^T z + z_box||_inf; gap:
    |x^T H x + f^T x + h^T z + ub^T z_ub - lb^T z_lb| with z_box = z_ub - z_lb."""

    primal: float
    dual: float
    gap: float


@njit
def _violation(cols, vals, h, lb, ub, x, active_tol):
    """(max violation of G x <= h and the box, rows with G x >= h - active_tol)."""
    worst, active = 0.0, 0
    for i in range(x.shape[0]):
        worst = max(worst, lb[i] - x[i], x[i] - ub[i])
    for r in range(h.shape[0]):
        s = -h[r]
        for c in range(4):
            s += vals[r, c] * x[cols[r, c]]
        worst = max(worst, s)
        if s >= -active_tol:
            active += 1
    return worst, active


@njit
def _residuals(Hb, f, cols, vals, h, lb, ub, x, z, zb):
    n = x.shape[0]
    grad = np.empty(n)
    gap = 0.0
    for i in range(n // 2):
        for a in range(2):
            hx = Hb[i, a, 0] * x[2 * i] + Hb[i, a, 1] * x[2 * i + 1]
            grad[2 * i + a] = hx + f[2 * i + a] + zb[2 * i + a]
            gap += x[2 * i + a] * hx + f[2 * i + a] * x[2 * i + a]
    for i in range(n):
        gap += ub[i] * max(zb[i], 0.0) + lb[i] * min(zb[i], 0.0)
    for r in range(h.shape[0]):
        gap += h[r] * z[r]
        for c in range(4):
            grad[cols[r, c]] += vals[r, c] * z[r]
    primal = _violation(cols, vals, h, lb, ub, x, 0.0)[0]
    return primal, np.abs(grad).max() if n else 0.0, abs(gap)


def constraint_violation(qp: QP, x: np.ndarray) -> float:
    """max((G x - h)+, (lb - x)+, (x - ub)+) for a candidate x (n,)."""
    return violation_and_active(qp, x, 0.0)[0]


def violation_and_active(qp: QP, x: np.ndarray, active_tol: float) -> tuple[float, int]:
    """The constraint violation of x and the number of rows with G x >= h - active_tol."""
    return _violation(qp.columns, qp.values, qp.h, qp.lb, qp.ub, np.asarray(x, float), active_tol)


def gradient_of_rows(qp: QP, z: np.ndarray) -> np.ndarray:
    """G^T z (n,) from the row pieces, without forming G."""
    if not qp.m:
        return np.zeros(qp.n)
    weighted = (qp.values * z[:, None]).reshape(-1)
    return np.bincount(qp.columns.reshape(-1), weighted, minlength=qp.n)


def residuals(qp: QP, x: np.ndarray, z: np.ndarray, z_box: np.ndarray) -> Residuals:
    """Residuals of (x, z, z_box); z >= 0 multiplies G, z_box = z_ub - z_lb multiplies the box."""
    as_f = [np.ascontiguousarray(v, dtype=float) for v in (x, z, z_box)]
    return Residuals(
        *_residuals(qp.H_blocks, qp.f, qp.columns, qp.values, qp.h, qp.lb, qp.ub, *as_f)
    )

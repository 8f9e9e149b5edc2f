"""KKT residuals of a returned solution, the same for every backend (qpbenchmark's definitions)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import QP


@dataclass(frozen=True)
class Residuals:
    """primal: max((G x - h)+, box excess); dual: ||H x + f + G^T z + z_box||_inf; gap."""

    primal: float
    dual: float
    gap: float


def constraint_violation(qp: QP, x: np.ndarray) -> float:
    """max((G x - h)+, (lb - x)+, (x - ub)+) for a candidate x (n,)."""
    rows = (qp.values * x[qp.columns]).sum(axis=1) - qp.h if qp.m else np.zeros(1)
    return float(max(rows.max(initial=0.0), (qp.lb - x).max(initial=0.0), (x - qp.ub).max()))


def gradient_of_rows(qp: QP, z: np.ndarray) -> np.ndarray:
    """G^T z (n,) from the row pieces, without forming G."""
    if not qp.m:
        return np.zeros(qp.n)
    weighted = (qp.values * z[:, None]).reshape(-1)
    return np.bincount(qp.columns.reshape(-1), weighted, minlength=qp.n)


def residuals(qp: QP, x: np.ndarray, z: np.ndarray, z_box: np.ndarray) -> Residuals:
    """Residuals of (x, z, z_box); z >= 0 multiplies G, z_box = z_ub - z_lb multiplies the box."""
    Hx = (qp.H_blocks @ x.reshape(-1, 2, 1)).reshape(-1)
    grad = Hx + qp.f + z_box + gradient_of_rows(qp, z)
    z_ub, z_lb = np.maximum(z_box, 0.0), np.maximum(-z_box, 0.0)
    gap = x @ Hx + qp.f @ x + qp.h @ z + qp.ub @ z_ub - qp.lb @ z_lb
    return Residuals(
        primal=constraint_violation(qp, x), dual=float(np.abs(grad).max()), gap=float(abs(gap))
    )

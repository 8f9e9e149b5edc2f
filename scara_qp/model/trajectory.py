"""Desired end-effector paths r_d(t) with exact derivatives, all robots evaluated at once.

Every kind is one case of r_d(t) = c + rho u(phase + omega t) + (B - A) tri(t / T), where tri is
the triangle wave 0 -> 1 -> 0 over one period: a circle has B = A, a line has rho = 0, a hold
has both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.jit import njit

KINDS = ("circle", "line", "hold")


@dataclass(frozen=True)
class Trajectories:
    """Path parameters for N robots, each array has N rows.

    center (N, 2) [m], radius (N,) [m], omega (N,) [rad/s], phase (N,) [rad],
    sweep (N, 2) [m] line vector end - start, line_period (N,) [s].
    """

    center: np.ndarray
    radius: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    sweep: np.ndarray
    line_period: np.ndarray

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """r_d(t) [m] and rdot_d(t) [m/s], each (N, 2) for scalar t or (T, N, 2) for t (T,)."""
        n = self.radius.shape[0]
        ts = np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)
        r, rdot = self._evaluate(np.repeat(ts[:, None], n, axis=1))
        if np.ndim(t) == 0:
            return r[0], rdot[0]
        return r.reshape(*np.shape(t), n, 2), rdot.reshape(*np.shape(t), n, 2)

    def at(self, times: np.ndarray) -> np.ndarray:
        """r_d [m] (T, N, 2) with robot i evaluated at its own times[:, i] (times (T, N))."""
        return self._evaluate(np.ascontiguousarray(times, dtype=float))[0]

    def _evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, rdot = np.empty((*times.shape, 2)), np.empty((*times.shape, 2))
        _evaluate(
            self.center,
            self.radius,
            self.omega,
            self.phase,
            self.sweep,
            self.line_period,
            times,
            r,
            rdot,
        )
        return r, rdot


@njit
def _evaluate(center, radius, omega, phase, sweep, period, ts, r, rdot):
    """Fill r, rdot (T, N, 2), robot i at times ts[:, i] (ts (T, N)); see the module docstring."""
    for k in range(ts.shape[0]):
        for i in range(center.shape[0]):
            a = phase[i] + omega[i] * ts[k, i]
            c, s = np.cos(a), np.sin(a)
            tau = ts[k, i] / period[i] - np.floor(ts[k, i] / period[i])
            up = tau < 0.5
            tri = 2.0 * tau if up else 2.0 - 2.0 * tau
            dtri = (2.0 if up else -2.0) / period[i]
            for x in range(2):
                circ = c if x == 0 else s
                dcirc = -s if x == 0 else c
                r[k, i, x] = center[i, x] + radius[i] * circ + sweep[i, x] * tri
                rdot[k, i, x] = radius[i] * omega[i] * dcirc + sweep[i, x] * dtri


def from_specs(specs: list[dict]) -> Trajectories:
    """Build Trajectories from validated per-robot tables (kind plus that kind's fields)."""
    n = len(specs)
    center, sweep = np.zeros((n, 2)), np.zeros((n, 2))
    radius, omega, phase, period = np.zeros(n), np.zeros(n), np.zeros(n), np.ones(n)
    for i, s in enumerate(specs):
        if s["kind"] == "circle":
            center[i], radius[i], phase[i] = s["center"], s["radius"], s["phase"]
            sign = 1.0 if s["direction"] == "ccw" else -1.0
            omega[i] = sign * 2.0 * np.pi / s["period"]
        elif s["kind"] == "line":
            center[i], sweep[i], period[i] = (
                s["start"],
                np.subtract(s["end"], s["start"]),
                s["period"],
            )
        else:
            center[i] = s["point"]
    return Trajectories(center, radius, omega, phase, sweep, period)

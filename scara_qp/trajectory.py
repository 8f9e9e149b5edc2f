"""Desired end-effector paths r_d(t) with exact derivatives, all robots evaluated at once.

Every kind is one case of r_d(t) = c + rho u(phase + omega t) + (B - A) tri(t / T), where tri is
the triangle wave 0 -> 1 -> 0 over one period: a circle has B = A, a line has rho = 0, a hold has both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
        """r_d(t) and rdot_d(t), each (N, 2) for scalar t or (T, N, 2) for t of shape (T,)."""
        t = np.asarray(t, dtype=float)[..., None]
        a = self.phase + self.omega * t
        cos, sin = np.cos(a)[..., None], np.sin(a)[..., None]
        rho, omega = self.radius[:, None], self.omega[:, None]
        tau = np.mod(t / self.line_period, 1.0)[..., None]
        tri = np.where(tau < 0.5, 2.0 * tau, 2.0 - 2.0 * tau)
        dtri = np.where(tau < 0.5, 2.0, -2.0) / self.line_period[:, None]
        circ = np.concatenate([cos, sin], axis=-1)
        dcirc = np.concatenate([-sin, cos], axis=-1)
        r = self.center + rho * circ + self.sweep * tri
        rdot = rho * omega * dcirc + self.sweep * dtri
        return r, rdot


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

"""The paper's recurrent neural network (eq. 26) as two backends: tracking mode and converged mode.

Integration: semi-implicit Euler (rnn_kernel). Substep rule: a = k0 tau <= a_max =
min(1, 1/(rho L)), L the infinity-norm bound of the network's linear part at this step
(rnn_kernel.step_bound), rho Lemma 1's constant (option rho; eq. 26 as printed has rho = 1).
Tracking mode runs exactly k0 dt of scaled network time per control step, in
n_sub = ceil(k0 dt / a_max) equal substeps (or `substeps` fixed by the user); the network state
(x, lambda) persists across control steps, lambda indexed by the QP's stable row ids.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..core.errors import BackendError
from ..model.problem import QP
from .base import EPS, Backend, Option, Solution, Status
from .kkt import gradient_of_rows
from .registry import register
from .rnn_kernel import HAVE_NUMBA, step_bound, substeps_numpy

if HAVE_NUMBA:
    from .rnn_kernel import substeps_compiled


class _Network(Backend):
    """State and one call of the discretised network shared by both modes."""

    package = None

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._lam = np.zeros(0)

    def _state(self, qp: QP) -> tuple[np.ndarray, np.ndarray]:
        if self._x is None or self._x.shape[0] != qp.n or self._lam.shape[0] != qp.n_candidates:
            self._x, self._lam = np.zeros(qp.n), np.zeros(qp.n_candidates)
        return self._x.copy(), self._lam[qp.row_id]

    def _keep(self, qp: QP, x: np.ndarray, lam: np.ndarray) -> None:
        self._x = x
        self._lam = np.zeros(qp.n_candidates)  # culled rows provably inactive: multiplier 0
        self._lam[qp.row_id] = lam

    def _run(self, qp: QP, x, lam, a: float, nsub: int, tol: float, check: int):
        cols = np.ascontiguousarray(qp.columns)
        vals = np.ascontiguousarray(qp.values)
        rho = self.settings["rho"]
        if self.settings["compiled"] and HAVE_NUMBA:
            return substeps_compiled(
                qp.H_blocks, qp.f, cols, vals, qp.h, qp.lb, qp.ub, x, lam, a, rho, nsub, tol, check
            )
        return substeps_numpy(
            qp.H_blocks, qp.f, qp.G, qp.h, qp.lb, qp.ub, x, lam, a, rho, nsub, tol, check
        )

    def _solution(self, qp: QP, x, lam, status: Status, iterations: int) -> Solution:
        """z = lambda; z_box = y - P_box(y), y = x - (H x + f + G^T z): the multiplier the
        network's projection carries (>= 0 only where it clips at the upper bound, <= 0 at the
        lower). Then the dual residual is |x - P_box(y)|, the network's distance from KKT."""
        grad = (qp.H_blocks @ x.reshape(-1, 2, 1)).reshape(-1) + qp.f + gradient_of_rows(qp, lam)
        y = x - grad
        z_box = y - np.clip(y, qp.lb, qp.ub)
        return Solution(x, lam, z_box, status, iterations)

    def _a_max(self, qp: QP) -> float:
        bound = self.settings["rho"] * step_bound(qp.H_blocks, qp.columns, qp.values, qp.n)
        return min(1.0, 1.0 / max(bound, 1e-300))


MAX_SUBSTEPS = 10**6  # per control step (measured: 26 ms a step at N = 3; 1e9 would take 26 s)
COMPILED = Option(bool, True, "use the numba kernel (False: the numpy loop, same iteration)")
RHO = Option(
    float,
    1.0,
    "Lemma 1's scaling constant in x' = k0 (-x + P(x - rho F(x))) (eq. 26 as printed: 1)",
    positive=True,
    high=1e6,
)


@register
class RNN(_Network):
    """Tracking mode (the paper): each step runs dt of network time from the previous state and
    returns the network's output x at its end, which the robot then executes for dt."""

    name = "rnn"
    exact = False
    options = {
        "k0": Option(
            float, 1e5, "network gain [1/s]: larger converges faster", positive=True, high=1e9
        ),
        "rho": RHO,
        "substeps": Option(
            int, 0, "substeps per control step (0: the stability rule)", low=0, high=MAX_SUBSTEPS
        ),
        "compiled": COMPILED,
    }

    def work_per_step(self, dt: float) -> float:
        """k0 dt max(1, rho): the stability rule's substeps per step with L taken as 1."""
        return max(1.0, self.settings["k0"] * dt * max(1.0, self.settings["rho"]))

    def start(self, dt: float) -> None:
        span = self.work_per_step(dt)
        if span > MAX_SUBSTEPS:  # the rule's count with L taken as 1, as the budget counts it
            raise BackendError(
                f"rnn: k0 dt max(1, rho) = {span:.3g} would take about that many substeps per "
                f"control step (the stability rule k0 dt / a_max, a_max = min(1, 1 / (rho L))); "
                f"at most {MAX_SUBSTEPS:g} are allowed: lower k0, rho or dt"
            )
        self.dt = dt
        self._warned = False
        self.reset()

    def solve(self, qp: QP) -> Solution:
        x, lam = self._state(qp)
        span = self.settings["k0"] * self.dt
        rule = math.ceil(span / self._a_max(qp))
        nsub = self.settings["substeps"] or rule
        if nsub < rule and not self._warned:
            self._warned = True
            warnings.warn(
                f"rnn: substeps = {nsub} is below the stability rule's {rule} at this step "
                f"(k0 dt / a_max, k0 = {self.settings['k0']:g}, rho = {self.settings['rho']:g}): "
                "the network may diverge; "
                "leave substeps at 0 to follow the rule",
                RuntimeWarning,
                stacklevel=2,
            )
        self._run(qp, x, lam, span / nsub, nsub, 0.0, 1)
        self._keep(qp, x, lam)
        return self._solution(qp, x, lam, Status.TRACKING, nsub)


@register
class ConvergedRNN(_Network):
    """Converged mode: the discretised network iterated from the previous solution until its
    natural residual max|x - P(x - g)|, |lam - (lam + G x - h)+| (checked through an upper
    bound where rho != 1, see rnn_kernel) is under eps (an iterative QP solver: a = a_max,
    residual checked every `check` iterations)."""

    name = "rnn-converged"
    exact = True
    options = {
        "eps": EPS,
        "max_iter": Option(int, 200_000, "iteration limit", low=1, high=10**7),
        "check": Option(int, 10, "iterations between residual checks", low=1),
        "rho": RHO,
        "warm_start": Option(bool, True, "start from the previous step's (x, lambda)"),
        "compiled": COMPILED,
    }

    def solve(self, qp: QP) -> Solution:
        if self.settings["warm_start"]:
            x, lam = self._state(qp)
        else:
            x, lam = np.zeros(qp.n), np.zeros(qp.m)
        tol = self.settings["eps"] or 1e-6
        its, res = self._run(
            qp, x, lam, self._a_max(qp), self.settings["max_iter"], tol, self.settings["check"]
        )
        finite = bool(np.isfinite(x).all() and np.isfinite(lam).all())
        status = Status.SOLVED if 0 <= res < tol else Status.MAX_ITER
        if not finite:
            status, x, lam = Status.FAILED, np.zeros(qp.n), np.zeros(qp.m)
        self._keep(qp, x, lam)
        return self._solution(qp, x, lam, status, its)

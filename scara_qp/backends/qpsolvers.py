"""Solvers through qpsolvers (a core dependency): `qpsolvers:<solver>` for any solver qpsolvers
finds, and `qpsolvers-naive`, the call most robotics code makes.

qpsolvers builds a fresh solver every call (no workspace, no warm start here). Its Solution
says only found or not, so statuses are SOLVED (found, finite x) or FAILED (not found, or a
qpsolvers error such as a non-positive-definite P for quadprog): qpsolvers does not tell an
infeasible QP from a numerical failure. Iterations are not reported (0). Whether an answer is
accurate is judged by the metrics (scara_qp.kkt.residuals), the same for every backend.
qpsolvers' z_box is z_ub - z_lb (its dual residual is P x + q + G^T z + z_box), our convention.
solver_time is qpsolvers' solution.solve_time: its perf_counter around the solver's own call,
without its conversions.
"""

from __future__ import annotations

from functools import cache
from typing import Any, ClassVar

import numpy as np

from ..core.errors import BackendError
from ..model.problem import QP
from .base import EPS, Backend, Option, Solution, Status, failed
from .registry import Factory, register, register_factory

# eps -> each solver's absolute and relative tolerances (qpbenchmark's translation). A solver
# missing here (or with none, like quadprog) gets no eps option: qpsolvers' defaults.
TOLERANCES: dict[str, tuple[str, ...]] = {
    "clarabel": ("tol_feas", "tol_gap_abs", "tol_gap_rel"),
    "daqp": ("primal_tol", "dual_tol"),
    "osqp": ("eps_abs", "eps_rel"),
    "piqp": ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"),
    "proxqp": ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"),
    "quadprog": (),
}


def tolerance_kwargs(solver: str, eps: float | None) -> dict[str, Any]:
    """The solver's keyword arguments for one accuracy knob (none for eps None)."""
    if eps is None:
        return {}
    out: dict[str, Any] = dict.fromkeys(TOLERANCES[solver], eps)
    if solver == "proxqp":  # ProxQP ignores its gap tolerances unless told to check the gap
        out["check_duality_gap"] = True
    return out


def _check_solver(solver: str, spec: str) -> None:
    """BackendError unless qpsolvers finds `solver` installed."""
    import qpsolvers

    if solver not in qpsolvers.available_solvers:
        raise BackendError(
            f"{spec}: qpsolvers finds no solver {solver!r}; available: "
            + ", ".join(qpsolvers.available_solvers)
        )


def _solution(qp: QP, found: bool, x: Any, z: Any, z_box: Any, solve_time: Any) -> Solution:
    """A Solution from qpsolvers' answer; absent duals are zeros."""
    if not found or x is None or not np.isfinite(x).all():
        return failed(qp)
    return Solution(
        x=np.asarray(x),
        z=np.zeros(qp.m) if z is None else np.asarray(z),
        z_box=np.zeros(qp.n) if z_box is None else np.asarray(z_box),
        status=Status.SOLVED,
        solver_time=solve_time,
    )


class QpsolversBackend(Backend):
    """qpsolvers.solve_problem with one solver, dense or sparse matrices (see `sparse`)."""

    solver: ClassVar[str]
    sparse_only: ClassVar[bool]  # qpsolvers lists the solver as sparse only

    @property
    def solver_package(self) -> str | None:
        return self.solver

    def solve(self, qp: QP) -> Solution:
        import qpsolvers

        if self.sparse_only or self.settings.get("sparse", False):
            P, G = qp.H_sparse, qp.G_sparse.tocsc()
        else:
            P, G = qp.H, qp.G
        problem = qpsolvers.Problem(P, qp.f, G, qp.h, lb=qp.lb, ub=qp.ub)
        kwargs = tolerance_kwargs(self.solver, self.settings.get("eps"))
        try:
            sol = qpsolvers.solve_problem(problem, solver=self.solver, **kwargs)
        except qpsolvers.QPError:  # e.g. quadprog's "matrix P is not positive definite"
            return failed(qp)
        return _solution(qp, sol.found, sol.x, sol.z, sol.z_box, sol.solve_time)


@cache
def make_qpsolvers_backend(solver: str) -> type[Backend]:
    """The backend class of `qpsolvers:<solver>` for a solver in qpsolvers.available_solvers.
    Options: eps where TOLERANCES names the solver's tolerances; sparse for a solver qpsolvers
    takes both dense and sparse (default False: dense); a sparse-only solver gets sparse
    matrices (QP.H_sparse, QP.G_sparse as CSC) always."""
    import qpsolvers

    name = f"qpsolvers:{solver}"
    _check_solver(solver, name)
    options: dict[str, Option] = {}
    if TOLERANCES.get(solver):
        options["eps"] = EPS
    both = solver in qpsolvers.sparse_solvers and solver in qpsolvers.dense_solvers
    if both:
        options["sparse"] = Option(bool, False, "pass sparse CSC matrices (False: dense)")
    attrs = {
        "name": name,
        "solver": solver,
        "options": options,
        "sparse_only": solver in qpsolvers.sparse_solvers and not both,
        "__doc__": f"{solver} through qpsolvers.solve_problem, a fresh solve every step.",
    }
    return type(f"Qpsolvers_{solver}", (QpsolversBackend,), attrs)


register_factory(
    Factory("qpsolvers", make_qpsolvers_backend, "qpsolvers:<solver> (any solver qpsolvers finds)")
)


@register
class QpsolversNaive(Backend):
    """The way most robotics code (mink, pink) calls a solver: every step a fresh dense
    qpsolvers.solve_qp(H, f, G, h, lb, ub, solver=...) with the solver's default settings and
    no workspace. solve_qp returns x only, so the duals are not reported (z = 0, z_box = 0;
    reports_duals = False tells the metrics to skip the dual residual). The dense G is built
    inside solve (QP.G), as such code builds its matrices each step. Default solver daqp: the
    one pink's and mink's examples pick when installed."""

    name = "qpsolvers-naive"
    package = None
    reports_duals: ClassVar[bool] = False
    options = {"solver": Option(str, "daqp", "the qpsolvers solver name")}

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        _check_solver(self.settings["solver"], self.name)

    @property
    def solver_package(self) -> str | None:
        return self.settings["solver"]

    def solve(self, qp: QP) -> Solution:
        import qpsolvers

        try:
            x = qpsolvers.solve_qp(
                qp.H, qp.f, qp.G, qp.h, lb=qp.lb, ub=qp.ub, solver=self.settings["solver"]
            )
        except qpsolvers.QPError:
            return failed(qp)
        return _solution(qp, x is not None, x, None, None, None)

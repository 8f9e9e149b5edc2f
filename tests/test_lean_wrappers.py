"""The leaner solver wrappers against their previous code paths (the solvers' public Python API
for OSQP; the copies, fancy-index scatters and per-step lookups before for Clarabel, ProxQP and
PIQP) on the same recorded closed-loop QP sequences: the same answers bit for bit."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from scara_qp import make_backend, simulate
from scara_qp.backends.base import Backend, Solution, Status, failed
from scara_qp.backends.clarabel import ABSENT_B, Clarabel
from scara_qp.backends.osqp import OSQP
from scara_qp.backends.patterns import triu_values
from scara_qp.backends.piqp import ABSENT_H, PIQP, same_pattern
from scara_qp.backends.piqp import STATUS as PIQP_STATUS
from scara_qp.backends.proxqp import GAP_TOL, INFINITY, ProxQP
from scara_qp.backends.proxqp import STATUS as PROXQP_STATUS
from scara_qp.model import scenario

SEQUENCES = [("paper-encounter", 3000), ("grid-16", 300)]


@cache
def recorded(spec: str, steps: int) -> tuple:
    sc = scenario.load(spec)
    return tuple(simulate(sc, make_backend("daqp"), steps=steps, keep_qps=True).qps)


def assert_same(lean: Backend, before: Backend, qps: tuple) -> int:
    """Solve qps with both in order; assert equal answers bit for bit. The number of steps on
    which the lean backend kept its solver (the in-place update path)."""
    active = kept = 0
    solver = None
    for qp in qps:
        a, b = lean.solve(qp), before.solve(qp)
        assert a.status is b.status and a.iterations == b.iterations
        for key in ("x", "z", "z_box"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
        active += bool((a.z > 0).any())
        kept += lean._solver is solver
        solver = lean._solver
    assert active > 0
    return kept


class PublicOSQP(OSQP):
    """The OSQP backend through osqp's public OSQP.update and OSQP.solve (as before)."""

    def _update(self, qp) -> None:
        self._solver.update(q=qp.f, l=self._l, u=self._u, Px=triu_values(qp.H_blocks), Ax=self._Ax)

    def _run(self):
        res = self._solver.solve(raise_error=False)
        return res.info, res.x, res.y


@pytest.mark.parametrize(("spec", "steps"), SEQUENCES)
def test_osqp_through_its_extension_is_its_public_api(spec: str, steps: int) -> None:
    pytest.importorskip("osqp")
    lean, public = make_backend("osqp"), PublicOSQP()
    assert getattr(lean, "_solver", None) is None  # (workspace made on the first solve)
    assert_same(lean, public, recorded(spec, steps))
    assert hasattr(lean._solver, "_solver")  # the extension path ran, not the fallback


class BeforeClarabel(Clarabel):
    """Clarabel's fill, update and answer as before: every slot cleared, P gathered by fancy
    indexing, status by name, x and z through np.array."""

    def _fill(self, qp, rows) -> None:
        R, n = self._slots.shape[0], qp.n
        self._Ax[self._slots] = 0.0
        self._Ax[self._slots[rows]] = qp.values
        self._b[:R] = ABSENT_B
        self._b[rows] = qp.h
        self._b[R : R + n] = qp.ub
        self._b[R + n :] = -qp.lb

    def _update(self, qp) -> None:
        self._solver.update(P=triu_values(qp.H_blocks), q=qp.f, A=self._Ax, b=self._b)

    def _answer(self, qp, sol, rows, solve_s) -> Solution:
        from scara_qp.backends.clarabel import STATUS

        status = STATUS.get(str(sol.status), Status.FAILED)
        x = np.array(sol.x)
        if status is Status.INFEASIBLE or not np.isfinite(x).all():
            bad = status if status is Status.INFEASIBLE else Status.FAILED
            return failed(qp, bad, int(sol.iterations))
        z = np.array(sol.z)
        R, n = self._slots.shape[0], qp.n
        return Solution(
            x=x,
            z=np.maximum(z[rows], 0.0),
            z_box=z[R : R + n] - z[R + n :],
            status=status,
            iterations=int(sol.iterations),
            solver_time=solve_s,
        )


class BeforeProxQP(ProxQP):
    """ProxQP's fill, update, answer and duality-gap test as before: every window slot cleared,
    QP.H (dense, made per QP), status by name, the gap's terms in a numpy array."""

    def _fill(self, qp) -> None:
        C, place = self._C.reshape(-1), self._window.place
        C[self._flat] = 0.0
        C[self._flat[place]] = qp.values
        self._u.fill(INFINITY)
        self._u[place] = qp.h

    def _update(self, qp) -> None:
        self._solver.update(
            H=qp.H, g=qp.f, C=self._C, l=self._l, u=self._u, l_box=qp.lb, u_box=qp.ub
        )

    def _run(self, qp) -> Solution:
        self._solver.solve()
        res = self._solver.results
        info = res.info
        status = PROXQP_STATUS.get(info.status.name, Status.FAILED)
        x = np.array(res.x)
        if status is Status.INFEASIBLE or not np.isfinite(x).all():
            bad = status if status is Status.INFEASIBLE else Status.FAILED
            return failed(qp, bad, int(info.iter))
        z = np.array(res.z)
        R = self._window.size
        return Solution(
            x=x,
            z=np.maximum(z[self._window.place], 0.0),
            z_box=z[R:],
            status=status,
            iterations=int(info.iter),
            solver_time=float(info.solve_time) * 1e-6,
        )

    def _complementary(self, sol, qp) -> bool:
        x = sol.x
        Hx = (qp.H_blocks @ x.reshape(-1, 2, 1)).reshape(-1)
        z_ub, z_lb = np.maximum(sol.z_box, 0.0), np.maximum(-sol.z_box, 0.0)
        terms = np.array([x @ Hx, qp.f @ x, qp.h @ sol.z, qp.ub @ z_ub, -(qp.lb @ z_lb)])
        tol = 10 * (self.settings["eps"] or GAP_TOL)
        return abs(terms.sum()) <= tol * max(1.0, float(np.abs(terms).max()))


class BeforePIQP(PIQP):
    """PIQP's G, H and answer as before: G in a new array each step by fancy-index scatters of
    a_i and a_j, P's data a new array, status by name."""

    def _setup_tables(self, qp) -> None:
        super()._setup_tables(qp)
        if self.settings["sparse"]:
            self._slots_i, self._slots_j = self._slots[:, :2].copy(), self._slots[:, 2:].copy()
        else:
            self._cols_i, self._cols_j = self._cols[:, :2].copy(), self._cols[:, 2:].copy()

    def _solve_dense(self, qp):
        n, m = qp.n, qp.m
        self._H.reshape(-1)[self._hslots] = qp.H_blocks.reshape(-1)
        Gt = np.zeros(n * m)
        rows = np.arange(m)[:, None]
        Gt[m * self._cols_i[qp.row_id] + rows] = qp.a_i
        Gt[m * self._cols_j[qp.row_id] + rows] = qp.a_j
        Gt = Gt.reshape(n, m)
        if self._solver is None or m != self._m:
            self._solver, self._m = self._new_solver(), m
            self._solver.setup(self._H, qp.f, None, None, Gt.T, None, qp.h, qp.lb, qp.ub)
        else:
            self._solver.update(P=self._H, c=qp.f, G=Gt.T, h_u=qp.h, x_l=qp.lb, x_u=qp.ub)
        return self._solver

    def _solve_sparse(self, qp):
        Gx, place = self._G.data, self._window.place
        Gx.fill(0.0)
        Gx[self._slots_i[place]], Gx[self._slots_j[place]] = qp.a_i, qp.a_j
        self._hu.fill(ABSENT_H)
        self._hu[place] = qp.h
        self._P.data = triu_values(qp.H_blocks)
        if self._solver is None:
            self._solver = self._new_solver()
            self._solver.setup(self._P, qp.f, None, None, self._G, None, self._hu, qp.lb, qp.ub)
        else:
            self._solver.update(P=self._P, c=qp.f, G=self._G, h_u=self._hu, x_l=qp.lb, x_u=qp.ub)
        return self._solver

    def solve(self, qp) -> Solution:
        sparse = self.settings["sparse"]
        if sparse:
            if self._window.refresh(qp):
                self._setup_tables(qp)
        elif qp.n != self._n or not same_pattern(self._candidates, qp):
            self._setup_tables(qp)
        try:
            solver = self._solve_sparse(qp) if sparse else self._solve_dense(qp)
            status = PIQP_STATUS.get(solver.solve().name, Status.FAILED)
        except ValueError:
            self.reset()
            return failed(qp)
        res = solver.result
        info = res.info
        x = np.array(res.x)
        if status is Status.INFEASIBLE or not np.isfinite(x).all():
            return failed(qp, status if status is Status.INFEASIBLE else Status.FAILED, info.iter)
        z = res.z_u[self._window.place] if sparse else np.array(res.z_u)
        return Solution(
            x=x,
            z=z,
            z_box=res.z_bu - res.z_bl,
            status=status,
            iterations=int(info.iter),
            solver_time=float(info.run_time),
        )


# spec: (package, previous path, whether it keeps its solver across steps)
BEFORE = {
    "clarabel": ("clarabel", BeforeClarabel, True),
    "clarabel:update=false": ("clarabel", BeforeClarabel, False),
    "proxqp": ("proxsuite", BeforeProxQP, True),
    "piqp": ("piqp", BeforePIQP, True),
    "piqp:sparse=true": ("piqp", BeforePIQP, True),
}


@pytest.mark.parametrize("spec", list(BEFORE))
@pytest.mark.parametrize(("scenario_name", "steps"), SEQUENCES)
def test_lean_wrapper_is_its_previous_path(spec: str, scenario_name: str, steps: int) -> None:
    package, before_class, keeps = BEFORE[spec]
    pytest.importorskip(package)
    lean = make_backend(spec)
    before = before_class(**lean.settings)
    assert type(lean) is before_class.__base__
    qps = recorded(scenario_name, steps)
    kept = assert_same(lean, before, qps)
    assert (kept > len(qps) // 2) is keeps  # the in-place update path ran on most steps


def dropping(qps: tuple, count: int) -> list:
    """count QPs from qps with m >= 3, each without one of its rows in turn: the row set
    changes on most steps while m often stays (what the kept scatter positions must notice)."""
    out = []
    for k, qp in enumerate(q for q in qps if q.m >= 3):
        if len(out) == count:
            break
        keep = np.delete(np.arange(qp.m), (k // 2) % qp.m)
        cut = {"values": qp.values[keep], "columns": qp.columns[keep], "h": qp.h[keep]}
        out.append(replace(qp, index=qp.index[:, keep], **cut))
    return out


@pytest.mark.parametrize("spec", list(BEFORE))
def test_lean_wrapper_follows_row_changes_at_the_same_count(spec: str) -> None:
    package, before_class, _ = BEFORE[spec]
    pytest.importorskip(package)
    lean = make_backend(spec)
    qps = dropping(recorded("grid-16", 300), 200)
    assert len(qps) == 200
    assert_same(lean, before_class(**lean.settings), tuple(qps))

"""osqp, clarabel and proxqp backends against quadprog (a dual active-set solver, called directly).

quadprog is independent of all three. Tolerances: x to X_TOL at eps = 1e-9 and KKT residuals
(scara_qp.backends.kkt.residuals) under KKT_TOL. Clarabel's x gets CLARABEL_X_TOL: an interior point
stopping at a relative gap of 1e-9 leaves x off by up to ~3e-6 along the weak directions of H
(eigenvalues down to ~1e-2), while its residuals stay ~1e-9.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from conftest import contact_qps, random_qps

from scara_qp import QP, BackendError, Builder
from scara_qp.backends import Status, make_backend
from scara_qp.backends import clarabel as clarabel_backend
from scara_qp.backends import osqp as osqp_backend
from scara_qp.backends import proxqp as proxqp_backend
from scara_qp.backends.kkt import residuals
from scara_qp.backends.patterns import Window
from scara_qp.model import scenario

quadprog = pytest.importorskip("quadprog")

MODELS = ("points", "closest", "capsules")
X_TOL = 1e-6
CLARABEL_X_TOL = 1e-5
KKT_TOL = 1e-6
HIGH = [  # eps = 1e-9, warm start on and off, Clarabel's update path on and off
    "osqp:eps=1e-9",
    "osqp:eps=1e-9,warm_start=false",
    "clarabel:eps=1e-9",
    "clarabel:eps=1e-9,update=false",
    "proxqp:eps=1e-9",
    "proxqp:eps=1e-9,warm_start=false",
]
DEFAULT = [
    "osqp",
    "osqp:warm_start=false",
    "clarabel",
    "clarabel:update=false",
    "proxqp",
    "proxqp:warm_start=false",
]


def x_tol(spec: str) -> float:
    return CLARABEL_X_TOL if spec.startswith("clarabel") else X_TOL


# ---- QPs and the reference ------------------------------------------------------------------


def reference(qp: QP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x*, z*, z_box* by quadprog on [-G; -I; I]^T x >= [-h; -ub; lb]."""
    m, n = qp.m, qp.n
    eye = np.eye(n)
    C = np.vstack([-qp.G, -eye, eye]).T
    b = np.concatenate([-qp.h, -qp.ub, qp.lb])
    x, _, _, _, lam, _ = quadprog.solve_qp(qp.H, -qp.f, C, b)
    return x, lam[:m], lam[m : m + n] - lam[m + n :]


@cache
def qp_set(model: str) -> tuple[list[QP], list[np.ndarray]]:
    """Unculled and culled contact QPs of one model with their reference minimisers."""
    qps = contact_qps(model, 10, 0, False) + contact_qps(model, 10, 1, True)
    return qps, [reference(qp)[0] for qp in qps]


def infeasible(qp: QP) -> QP:
    """qp with row 0 asking for more than the box allows: a_i x_i + a_j x_j <= -(10 top + 1),
    top = the largest value the row's left side takes in the box."""
    top = (np.abs(qp.values[0]) * qp.ub[qp.columns[0]]).sum()
    h = qp.h.copy()
    h[0] = -10 * top - 1.0
    return dataclasses.replace(qp, h=h)


@cache
def drift_qps(model: str) -> list[QP]:
    """A closed-loop-like sequence: paper-encounter (gain 1, culled) driven by the reference
    answer over 0.02 s per QP, 60 QPs from q0."""
    sc = scenario.load("paper-encounter", ["safety.gain=1.0"], model=model)
    builder, q, out = Builder(sc), sc.q0.copy(), []
    for k in range(60):
        qp = builder.build(q, 0.02 * k)
        out.append(qp)
        q = q + 0.02 * reference(qp)[0].reshape(q.shape)
    return out


@cache
def sequence() -> list[QP]:
    """One run through all models: random culled QPs (m varies), contact QPs, a drift, and an
    infeasible QP in each model's part, made of a QP whose row 0 the next QP culls (so a kept
    bound of an absent row would show); a new model is a new candidate table."""
    out: list[QP] = []
    for model in MODELS:
        culled = random_qps("paper-encounter", model, 6, 2, cull=True)
        part = culled + contact_qps(model, 6, 3, True) + drift_qps(model)[::3]
        pairs = enumerate(zip(part, part[1:], strict=False))
        k = next(i + 1 for i, (a, b) in pairs if a.m and a.row_id[0] not in b.row_id)
        out += part[:k] + [infeasible(part[k - 1])] + part[k:]
    return out


def test_qp_set_is_demanding(model: str) -> None:
    """The reference is a KKT point, and the set has active barrier rows (with the clipped
    unconstrained minimiser violating a row) and active box bounds; the culled sequence has
    varying m and its drift part active rows."""
    qps, refs = qp_set(model)
    rows = box = 0
    for qp, x in zip(qps, refs, strict=True):
        _, z, z_box = reference(qp)
        r = residuals(qp, x, z, z_box)
        assert max(r.primal, r.dual, r.gap) < 1e-9, r
        free = np.clip(np.linalg.solve(qp.H, -qp.f), qp.lb, qp.ub)
        rows += bool(qp.m and (qp.G @ free > qp.h + 1e-9).any() and (z > 1e-6).any())
        box += bool((np.abs(z_box) > 1e-6).any())
    assert rows >= len(qps) // 2 and box >= len(qps) // 2, (rows, box)
    drift = drift_qps(model)
    assert sum(bool((reference(qp)[1] > 1e-6).any()) for qp in drift) >= 10
    assert len({qp.m for qp in sequence()}) >= 5


# ---- agreement and KKT residuals -------------------------------------------------------------


def check(qp: QP, sol, x_ref: np.ndarray, tol: float) -> None:
    assert sol.status is Status.SOLVED, sol.status
    assert sol.x.shape == (qp.n,) and sol.z.shape == (qp.m,) and sol.z_box.shape == (qp.n,)
    assert np.abs(sol.x - x_ref).max() < tol
    assert sol.z.min(initial=0.0) >= 0.0
    r = residuals(qp, sol.x, sol.z, sol.z_box)
    assert max(r.primal, r.dual, r.gap) < KKT_TOL, r
    assert sol.iterations >= 0 and sol.solver_time is not None and sol.solver_time >= 0


@pytest.mark.parametrize("spec", HIGH)
def test_high_accuracy(spec: str, model: str) -> None:
    backend = make_backend(spec)
    qps, refs = qp_set(model)
    for qp, x_ref in zip(qps, refs, strict=True):
        check(qp, backend.solve(qp), x_ref, x_tol(spec))


def scaled_residuals(qp: QP, sol) -> tuple[float, float, float]:
    """Primal, dual residuals and duality gap over the sizes of their terms (as OSQP's stopping
    test measures them; 1 + the largest term)."""
    x, z, z_box = sol.x, sol.z, sol.z_box
    r = residuals(qp, x, z, z_box)
    Hx = qp.H @ x
    z_ub, z_lb = np.maximum(z_box, 0), np.maximum(-z_box, 0)
    primal = 1 + max(np.abs(qp.G @ x).max(initial=0), np.abs(x).max())
    dual = 1 + max(np.abs(Hx).max(), np.abs(qp.G.T @ z + z_box).max(), np.abs(qp.f).max())
    gap = 1 + max(abs(x @ Hx), abs(qp.f @ x), abs(qp.h @ z), abs(qp.ub @ z_ub), abs(qp.lb @ z_lb))
    return r.primal / primal, r.dual / dual, r.gap / gap


@pytest.mark.parametrize("spec", DEFAULT)
def test_default_settings(spec: str, model: str) -> None:
    """At the solvers' own tolerances (OSQP 1e-3, ProxQP 1e-5, Clarabel 1e-8) the scaled
    residuals and gap meet 1e-3. x itself is off by up to ~2e-2 for OSQP (2e-3 for ProxQP) on
    these ill-conditioned H, so x is compared for Clarabel only."""
    backend = make_backend(spec)
    qps, refs = qp_set(model)
    for qp, x_ref in zip(qps, refs, strict=True):
        sol = backend.solve(qp)
        assert sol.status is Status.SOLVED, sol.status
        assert max(scaled_residuals(qp, sol)) < 1e-3, scaled_residuals(qp, sol)
        if spec.startswith("clarabel"):
            assert np.abs(sol.x - x_ref).max() < 1e-3


@pytest.mark.parametrize("spec", HIGH)
def test_one_instance_through_a_sequence(spec: str) -> None:
    """QPs with varying m, three candidate tables and infeasible QPs through ONE backend give
    the answers of fresh instances (and of the reference); the infeasible ones do not raise."""
    backend = make_backend(spec)
    for qp in sequence():
        sol, fresh = backend.solve(qp), make_backend(spec).solve(qp)
        if qp.m and qp.h.min() < 0:
            assert sol.status in (Status.INFEASIBLE, Status.FAILED)
            assert fresh.status in (Status.INFEASIBLE, Status.FAILED)
            continue
        check(qp, sol, reference(qp)[0], x_tol(spec))
        assert np.abs(sol.x - fresh.x).max() < x_tol(spec)


@pytest.mark.parametrize("spec", HIGH + DEFAULT)
def test_infeasible(spec: str, model: str) -> None:
    backend = make_backend(spec)
    for qp in qp_set(model)[0][:4]:
        sol = backend.solve(infeasible(qp))
        assert sol.status in (Status.INFEASIBLE, Status.FAILED), sol.status
        assert np.isfinite(sol.x).all() and sol.x.shape == (qp.n,) and sol.z.shape == (qp.m,)


@pytest.mark.parametrize("spec", ["proxqp", "proxqp:warm_start=false"])
def test_proxqp_starts_afresh_after_a_failure(spec: str) -> None:
    """After a QP it does not solve, the next solve runs as in a fresh instance (no warm start
    from the diverged iterate): same iterations."""
    backend = make_backend(spec)
    qps = qp_set("points")[0]
    for bad, good in zip(qps[:5], qps[1:6], strict=True):
        backend.solve(infeasible(bad))
        assert backend.solve(good).iterations == make_backend(spec).solve(good).iterations


# ---- workspaces and warm start ---------------------------------------------------------------


def fewer_rows(qp: QP, keep: np.ndarray) -> QP:
    """qp with only the rows `keep` (a culled step whose row set is a subset)."""
    return dataclasses.replace(
        qp, values=qp.values[keep], columns=qp.columns[keep], index=qp.index[:, keep], h=qp.h[keep]
    )


@pytest.mark.parametrize(
    "spec", ["osqp:eps=1e-9", "clarabel:eps=1e-9", "proxqp:eps=1e-9", "piqp:eps=1e-9,sparse=true"]
)
def test_workspace_window(spec: str) -> None:
    """The update path keeps one solver while the rows present stay in its window (m varying);
    a row outside it rebuilds the solver on a window that then holds both row sets; another
    candidate table starts anew; the window stays within SLACK x m + SPARE rows. Every answer
    matches a fresh instance. clarabel:update=false builds one solver per QP."""
    backend = make_backend(spec)
    qps = [qp for qp in contact_qps("points", count=16, seed=5, cull=True) if qp.m >= 2]
    first = qps[0]
    other = next(qp for qp in qps if not set(qp.row_id) <= set(first.row_id))
    tol = 1e-4  # interior point at eps = 1e-9 (see test_backends_dense.IPM_TOL)

    def solve_and_check(qp: QP) -> None:
        np.testing.assert_allclose(backend.solve(qp).x, make_backend(spec).solve(qp).x, atol=tol)

    solve_and_check(first)
    kept = backend._solver
    solve_and_check(fewer_rows(first, np.arange(1, first.m)))
    assert backend._solver is kept
    solve_and_check(other)
    assert backend._solver is not kept
    window = set(backend._window.ids.tolist())
    assert set(first.row_id) | set(other.row_id) <= window or len(window) == other.m
    for qp in qps:
        solve_and_check(qp)
        assert backend._window.size <= Window.SLACK * qp.m + Window.SPARE
    kept = backend._solver
    backend.solve(contact_qps("capsules", 1, 4, True)[0])
    assert backend._solver is not kept
    if spec.startswith("clarabel"):
        rebuilt = make_backend("clarabel:update=false")
        rebuilt.solve(first)
        kept = rebuilt._solver
        rebuilt.solve(fewer_rows(first, np.arange(1, first.m)))
        assert rebuilt._solver is not kept


@pytest.mark.parametrize("name", ["osqp", "proxqp"])
def test_warm_start_is_used(name: str) -> None:
    """Re-solving the same QP: warm started it takes fewer iterations than cold."""
    qp = qp_set("points")[0][0]
    counts = {}
    for warm in (True, False):
        backend = make_backend(name, eps=1e-9, warm_start=warm)
        backend.solve(qp)
        counts[warm] = backend.solve(qp).iterations
    assert counts[True] < counts[False], counts


# ---- statuses and options --------------------------------------------------------------------


SOLVED = {"osqp": "OSQP_SOLVED", "clarabel": "Solved", "proxqp": "PROXQP_SOLVED"}


def solver_statuses(name: str) -> set[str]:
    """Every status the installed solver package defines, by name."""
    if name == "osqp":
        import osqp

        return {s.name for s in osqp.SolverStatus}
    if name == "clarabel":
        import clarabel

        S = clarabel.SolverStatus
        return {k for k, v in vars(S).items() if isinstance(v, S)}
    from proxsuite import proxqp

    return set(proxqp.QPSolverOutput.__members__)


@pytest.mark.parametrize(
    ("name", "module"),
    [("osqp", osqp_backend), ("clarabel", clarabel_backend), ("proxqp", proxqp_backend)],
)
def test_status_map_covers_the_solver(name: str, module) -> None:
    statuses = solver_statuses(name)
    assert len(statuses) >= 6
    assert set(module.STATUS) == statuses
    assert all(isinstance(v, Status) for v in module.STATUS.values())
    assert module.STATUS[SOLVED[name]] is Status.SOLVED


def test_options() -> None:
    assert set(make_backend("osqp").options) == {
        "eps",
        "warm_start",
        "max_iter",
        "polish",
        "adaptive_rho",
    }
    assert set(make_backend("clarabel").options) == {"eps", "max_iter", "update"}
    assert set(make_backend("proxqp").options) == {"eps", "warm_start", "max_iter"}
    with pytest.raises(BackendError, match="adaptive_rho must be one of 0, 1, 2, 3"):
        make_backend("osqp:adaptive_rho=7")
    qp = qp_set("closest")[0][0]
    assert make_backend("osqp:max_iter=25,eps=1e-12").solve(qp).status is Status.MAX_ITER
    assert make_backend("clarabel:max_iter=2").solve(qp).status is Status.MAX_ITER
    assert make_backend("proxqp:max_iter=1,eps=1e-12").solve(qp).status is Status.MAX_ITER

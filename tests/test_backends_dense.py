"""daqp, quadprog, piqp, the qpsolvers backends and reference_solve against independent solves."""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from conftest import contact_qps

from scara_qp import QP, BackendError, Builder
from scara_qp.backends import REGISTRY, Status, daqp_capi, make_backend, reference
from scara_qp.backends import daqp as daqp_backend
from scara_qp.backends import piqp as piqp_backend
from scara_qp.backends import quadprog as quadprog_backend
from scara_qp.backends.base import failed
from scara_qp.backends.kkt import residuals
from scara_qp.backends.qpsolvers import make_qpsolvers_backend
from scara_qp.model import scenario
from scara_qp.model.scenario import MODELS

qpsolvers = pytest.importorskip("qpsolvers")

# qpsolvers' own chatter on failed or infeasible solves (osqp's raise_error default, clarabel's
# status warning): not ours to fix, and not errors.
pytestmark = pytest.mark.filterwarnings(
    "ignore::PendingDeprecationWarning",
    "ignore:Clarabel.rs terminated:UserWarning",
    "ignore:OSQP exited with status:UserWarning",
)

EXACT_TOL = 1e-8  # active-set solvers against an active-set reference: both exact
# Interior-point and ADMM answers at eps = 1e-9 stop with complementarity mu ~ 1e-9 left: a bound
# at slack s keeps a multiplier ~ mu / s, which moves x by ~ mu / (s lambda_min(H)) with
# lambda_min(H) ~ 1e-2 here: up to ~2e-5 on these QPs, so x is compared to IPM_TOL and the
# objective (first-order insensitive to that error) to OBJ_TOL.
IPM_TOL = 1e-4
OBJ_TOL = 1e-7
KKT_TOL = 1e-6


# ---- QPs and independent reference solves ----------------------------------------------------


def quadprog_direct(qp: QP) -> np.ndarray:
    """x* by quadprog.solve_qp on the plain stacked constraints [-G; I; -I]^T x >= [-h; lb; -ub]."""
    quadprog = pytest.importorskip("quadprog")
    eye = np.eye(qp.n)
    C = np.vstack([-qp.G, eye, -eye]).T
    return quadprog.solve_qp(qp.H, -qp.f, C, np.concatenate([-qp.h, qp.lb, -qp.ub]))[0]


def daqp_direct(qp: QP) -> np.ndarray:
    """x* by daqp.solve with the box as general rows of A (no simple bounds)."""
    import daqp

    A = np.vstack([qp.G, np.eye(qp.n)])
    bu = np.concatenate([qp.h, qp.ub])
    bl = np.concatenate([np.full(qp.m, -1e30), qp.lb])
    x, _, flag, _ = daqp.solve(
        qp.H, qp.f, A, bu, bl, np.zeros(qp.m + qp.n, dtype=np.int32), primal_tol=1e-12
    )
    assert flag == 1
    return x


@cache
def qp_set(model: str) -> tuple[list[QP], list[np.ndarray], list[np.ndarray]]:
    """QPs of one model with their quadprog and daqp reference minimisers."""
    qps = contact_qps(model)
    return qps, [quadprog_direct(qp) for qp in qps], [daqp_direct(qp) for qp in qps]


def independent(spec: str, model: str) -> tuple[list[QP], list[np.ndarray]]:
    """The QP set and a reference from a solver other than the one `spec` runs."""
    qps, by_quadprog, by_daqp = qp_set(model)
    return qps, by_daqp if "quadprog" in spec else by_quadprog


def test_qp_set_is_demanding(model: str) -> None:
    """The set has active barrier rows (the clipped unconstrained minimiser violates a row) and
    active box bounds, and the two references agree (with a third, Clarabel, loosely)."""
    qps, by_quadprog, by_daqp = qp_set(model)
    rows = box = 0
    for qp, xq, xd in zip(qps, by_quadprog, by_daqp, strict=True):
        free = np.clip(np.linalg.solve(qp.H, -qp.f), qp.lb, qp.ub)
        rows += bool((qp.G @ free > qp.h + 1e-9).any() and (qp.G @ xq > qp.h - 1e-9).any())
        box += bool((np.minimum(xq - qp.lb, qp.ub - xq) < 1e-9).any())
        assert np.abs(xq - xd).max() < 1e-9
    assert rows >= len(qps) // 3 and box >= len(qps) // 3, (rows, box)
    clarabel = make_backend("qpsolvers:clarabel:eps=1e-10")
    for qp, xq in zip(qps, by_quadprog, strict=True):
        assert np.abs(clarabel.solve(qp).x - xq).max() < IPM_TOL


# ---- agreement and KKT residuals -------------------------------------------------------------


def check(qp: QP, sol, x_ref: np.ndarray, tol: float, duals: bool = True) -> None:
    assert sol.status is Status.SOLVED, sol.status
    assert np.abs(sol.x - x_ref).max() < tol
    assert abs(qp.objective(sol.x) - qp.objective(x_ref)) < OBJ_TOL * (1 + abs(qp.objective(x_ref)))
    assert sol.z.shape == (qp.m,) and sol.z_box.shape == (qp.n,)
    r = residuals(qp, sol.x, sol.z, sol.z_box)
    assert r.primal < KKT_TOL
    if duals:
        assert sol.z.min(initial=0.0) > -KKT_TOL
        assert r.dual < KKT_TOL and r.gap < KKT_TOL, r


OWN = {
    "daqp:eps=1e-9": EXACT_TOL,
    "daqp:eps=1e-9,warm_start=false": EXACT_TOL,
    "daqp": EXACT_TOL,
    "daqp:c_api=false": EXACT_TOL,
    "quadprog": EXACT_TOL,
    "piqp:eps=1e-9": IPM_TOL,
    "piqp:eps=1e-9,sparse=true": IPM_TOL,
    "qpsolvers-naive": EXACT_TOL,
    "qpsolvers-naive:solver=quadprog": EXACT_TOL,
}


@pytest.mark.parametrize("spec", list(OWN))
def test_backend_agrees(spec: str, model: str) -> None:
    if "quadprog" in spec:
        pytest.importorskip("quadprog")
    backend = make_backend(spec)
    duals = getattr(backend, "reports_duals", True)
    qps, refs = independent(spec, model)
    for qp, x_ref in zip(qps, refs, strict=True):
        sol = backend.solve(qp)
        check(qp, sol, x_ref, OWN[spec], duals)
        if not duals:
            assert not sol.z.any() and not sol.z_box.any()


def qpsolvers_specs() -> list[str]:
    """Every qpsolvers:<solver> that qpsolvers finds, at eps = 1e-9 where it has eps, and sparse
    too where it takes both."""
    out = []
    for solver in qpsolvers.available_solvers:
        cls = make_qpsolvers_backend(solver)
        spec = f"qpsolvers:{solver}" + (":eps=1e-9" if "eps" in cls.options else "")
        out.append(spec)
        if "sparse" in cls.options:
            out.append(spec + (",sparse=true" if "eps" in cls.options else ":sparse=true"))
    return out


# Solvers that qpsolvers reports not found on some of these feasible QPs: ProxQP through
# qpsolvers' fresh dense/sparse solve says PROXQP_PRIMAL_INFEASIBLE after a few iterations on
# 3 of the 36 (the proxqp backend solves them). Those come back FAILED, never wrong.
SPURIOUS_FAILURES = {"proxqp": 3}


@pytest.mark.parametrize("spec", qpsolvers_specs())
def test_qpsolvers_backend_agrees(spec: str, model: str) -> None:
    backend = make_backend(spec)
    solver = spec.split(":")[1]
    qps, refs = independent(spec, model)
    failures = 0
    for qp, x_ref in zip(qps, refs, strict=True):
        sol = backend.solve(qp)
        if sol.status is Status.FAILED and failures < SPURIOUS_FAILURES.get(solver, 0):
            failures += 1
            continue
        check(qp, sol, x_ref, EXACT_TOL if solver in ("daqp", "quadprog") else IPM_TOL)


def test_reference_solve(model: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """reference_solve (DAQP) matches quadprog; with DAQP failing, Clarabel's second opinion."""
    qps, by_quadprog, _ = qp_set(model)
    for qp, x_ref in zip(qps, by_quadprog, strict=True):
        check(qp, reference.reference_solve(qp), x_ref, EXACT_TOL)
    monkeypatch.setattr(reference, "_daqp", lambda qp: failed(qp))
    for qp, x_ref in list(zip(qps, by_quadprog, strict=True))[:4]:
        sol = reference.reference_solve(qp)
        assert sol.status in (Status.SOLVED, Status.INACCURATE)
        assert np.abs(sol.x - x_ref).max() < IPM_TOL


# ---- workspaces: varying rows, other scenarios, warm start -----------------------------------

WORKSPACE = [
    "daqp:eps=1e-9",
    "daqp:eps=1e-9,warm_start=false",
    "daqp:eps=1e-9,c_api=false",
    "quadprog",
    "piqp:eps=1e-9",
    "piqp:eps=1e-9,sparse=true",
]


@pytest.mark.parametrize("spec", WORKSPACE)
def test_varying_rows_and_scenarios(spec: str) -> None:
    """One instance through culled QPs of changing m, interleaved with QPs of other models
    (another candidate table: the workspace is rebuilt)."""
    if "quadprog" in spec:
        pytest.importorskip("quadprog")
    culled = contact_qps("points", count=16, seed=5, cull=True)
    assert len({qp.m for qp in culled}) >= 3
    other = contact_qps("capsules", count=4, seed=6) + contact_qps("closest", count=4, seed=7)
    sequence = culled[:8] + other[:4] + culled[8:] + other[4:]
    backend = make_backend(spec)
    tol = IPM_TOL if "piqp" in spec else EXACT_TOL
    for qp in sequence:
        x_ref = daqp_direct(qp) if "quadprog" in spec else quadprog_direct(qp)
        check(qp, backend.solve(qp), x_ref, tol)


def test_daqp_warm_start() -> None:
    """A repeated QP takes at most one iteration warm and as many as the first cold; along a
    closed loop near contact, warm starting saves iterations and changes no answer."""
    qps, _, _ = qp_set("points")
    qp = max(qps, key=lambda q: make_backend("daqp").solve(q).iterations)
    warm, cold = make_backend("daqp"), make_backend("daqp:warm_start=false")
    first = cold.solve(qp).iterations
    assert first >= 2 and cold.solve(qp).iterations == first
    warm.solve(qp)
    assert warm.solve(qp).iterations <= 1
    sc = scenario.load("paper-encounter", ["safety.cull=true", "safety.gain=1.0"], "capsules")
    builder, q, dt = Builder(sc), sc.q0.copy(), 0.01
    warm, cold = make_backend("daqp"), make_backend("daqp:warm_start=false")
    its_warm = its_cold = active = 0
    for k in range(150):
        qp = builder.build(q, k * dt)
        a, b = warm.solve(qp), cold.solve(qp)
        assert np.abs(a.x - b.x).max() < 1e-12
        its_warm, its_cold = its_warm + a.iterations, its_cold + b.iterations
        active += bool((a.z > 0).any())
        q = q + dt * a.x.reshape(q.shape)
    assert active >= 50 and its_warm < 0.8 * its_cold, (active, its_warm, its_cold)


def contact_loop(steps: int = 150) -> list[QP]:
    """The QPs of a closed loop near contact (capsules, gain 1: rows bind on most steps),
    driven by daqp; the same sequence every call."""
    sc = scenario.load("paper-encounter", ["safety.cull=true", "safety.gain=1.0"], "capsules")
    builder, q, dt, be = Builder(sc), sc.q0.copy(), 0.01, make_backend("daqp:c_api=false")
    qps = []
    for k in range(steps):
        qps.append(builder.build(q, k * dt))
        q = q + dt * be.solve(qps[-1]).x.reshape(q.shape)
    return qps


def test_daqp_c_api_is_used() -> None:
    """The pinned daqp 0.11 passes daqp_capi's layout checks, so the default backend calls the C
    function; c_api=false goes through daqp.solve."""
    assert daqp_capi.load() is not None
    assert make_backend("daqp").path == "c_api"
    assert make_backend("daqp:c_api=false").path == "daqp.solve"


@pytest.mark.parametrize("options", ["", "eps=1e-9", "warm_start=false", "max_iter=2"])
def test_daqp_c_api_same_as_daqp_solve(options: str) -> None:
    """Step by step along a contact loop (and through an infeasible QP, which resets the warm
    start), the C call and daqp.solve give identical x, duals, status and iterations."""
    qps = contact_loop()
    qps.insert(60, infeasible(qps[60]))
    tail = f",{options}" if options else ""
    direct, wrapper = (
        make_backend(f"daqp:c_api=true{tail}"),
        make_backend(f"daqp:c_api=false{tail}"),
    )
    statuses = set()
    for qp in qps:
        a, b = direct.solve(qp), wrapper.solve(qp)
        assert a.status is b.status and a.iterations == b.iterations
        for u, v in ((a.x, b.x), (a.z, b.z), (a.z_box, b.z_box)):
            assert np.array_equal(u, v)
        if a.status is Status.SOLVED:
            assert a.solver_time > 0 and b.solver_time > 0
        statuses.add(a.status)
    limited = options == "max_iter=2"  # then the infeasible QP stops at the limit too
    assert Status.SOLVED in statuses and (limited or Status.INFEASIBLE in statuses)
    assert (Status.MAX_ITER in statuses) == limited


def test_daqp_sense_warm_start_is_dual_start() -> None:
    """The working set the backend writes into sense is what daqp.solve's own dual_start makes of
    the previous step's multipliers mapped by row id (an independent warm start): same x and
    iterations every step."""
    import daqp

    qps = contact_loop()
    backend = make_backend("daqp:c_api=false,structured=false")
    prev = None
    for qp in qps:
        sol = backend.solve(qp)
        bu, bl = np.concatenate([qp.ub, qp.h]), np.concatenate([qp.lb, np.full(qp.m, -1e30)])
        kw = {}
        if prev is not None:
            by_id = dict(zip(prev[0].row_id.tolist(), prev[1].z.tolist(), strict=True))
            rows = [by_id.get(r, 0.0) for r in qp.row_id.tolist()]
            kw["dual_start"] = np.concatenate([prev[1].z_box, rows])
        x, _, _, info = daqp.solve(qp.H, qp.f, qp.G, bu, bl, **kw)
        assert np.array_equal(sol.x, x) and sol.iterations == info["iterations"]
        prev = (qp, sol)


def test_daqp_structured_form_is_the_same_qp() -> None:
    """The structured form (y = R x, identity Hessian) gives the dense form's answer to rounding,
    x and every multiplier, step by step along the contact loop (rows active) and on the contact
    QP sets (box bounds active too); a singular block (regularization 0, straight elbow) makes
    that step dense."""
    qps = contact_loop() + [qp for model in MODELS for qp in qp_set(model)[0]]
    structured, dense = make_backend("daqp"), make_backend("daqp:structured=false")
    active = box = 0
    for qp in qps:
        assert structured.prepare(qp)[0] and not dense.prepare(qp)[0]
        a, b = structured.solve(qp), dense.solve(qp)
        assert a.status is b.status is Status.SOLVED
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-11)
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.z_box, b.z_box, rtol=0, atol=1e-9)
        active, box = active + bool((a.z > 0).any()), box + bool(a.z_box.any())
    assert active >= 80 and box >= 25, (active, box)
    singular = singular_qp()
    assert not make_backend("daqp").prepare(singular)[0]


def test_daqp_c_api_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """Another daqp version, or a check QP that disagrees, leaves the backend on daqp.solve."""
    import daqp

    api = daqp_capi.load()

    def perturbed(*args, **kwargs):
        x, fval, flag, info = daqp.solve(*args, **kwargs)
        return x + 1e-15, fval, flag, info

    assert not daqp_capi._agrees(api, perturbed)
    monkeypatch.setattr(daqp_capi.metadata, "version", lambda name: "0.12.0")
    daqp_capi.load.cache_clear()
    try:
        assert daqp_capi.load() is None
        backend = make_backend("daqp")
        assert backend.path == "daqp.solve"
        qp = contact_loop(20)[-1]
        assert np.array_equal(backend.solve(qp).x, make_backend("daqp:c_api=false").solve(qp).x)
    finally:
        daqp_capi.load.cache_clear()


# ---- hard QPs: infeasible, singular H, iteration limits --------------------------------------


def infeasible(qp: QP) -> QP:
    """qp with its first row's h far below anything the box allows (min over the box of the row's
    left side is -sum |a| qdot_max)."""
    lowest = -(np.abs(qp.values[0]) * qp.ub[qp.columns[0]]).sum()
    h = qp.h.copy()
    h[0] = lowest - 1.0
    return dataclasses.replace(qp, h=h)


HARD = [
    "daqp",
    "daqp:warm_start=false",
    "daqp:c_api=false",
    "quadprog",
    "piqp",
    "piqp:sparse=true",
    "qpsolvers-naive",
]


@pytest.mark.parametrize("spec", HARD + qpsolvers_specs())
def test_infeasible(spec: str) -> None:
    """INFEASIBLE (or FAILED where the solver cannot tell) and no exception; the instance then
    solves the next feasible QP."""
    if "quadprog" in spec:
        pytest.importorskip("quadprog")
    qps, by_quadprog, by_daqp = qp_set("points")
    backend = make_backend(spec)
    backend.solve(qps[0])
    sol = backend.solve(infeasible(qps[0]))
    own = spec.partition(":")[0] in ("daqp", "quadprog", "piqp")
    assert sol.status in ((Status.INFEASIBLE,) if own else (Status.INFEASIBLE, Status.FAILED))
    assert not sol.ok
    assert np.abs(backend.solve(qps[1]).x - by_daqp[1]).max() < IPM_TOL
    assert reference.reference_solve(infeasible(qps[0])).status is Status.INFEASIBLE


def singular_qp() -> QP:
    """regularization 0 and straight elbows (q2 = 0): every J_i2 has rank 1, H is singular."""
    sc = scenario.load("paper-encounter", ["control.regularization=0", "safety.cull=false"])
    q = sc.q0.copy()
    q[:, 1] = 0.0
    qp = Builder(sc).build(q, 0.0)
    assert np.linalg.eigvalsh(qp.H).min() < 1e-12
    return qp


@pytest.mark.parametrize(
    "spec", ["quadprog", "qpsolvers:quadprog", "qpsolvers-naive:solver=quadprog"]
)
def test_singular_h_quadprog(spec: str) -> None:
    pytest.importorskip("quadprog")
    assert make_backend(spec).solve(singular_qp()).status is Status.FAILED


@pytest.mark.parametrize("spec", ["daqp", "daqp:c_api=false", "piqp", "piqp:sparse=true"])
def test_singular_h_regularising_solvers(spec: str) -> None:
    """DAQP (proximal regularisation) and PIQP (proximal IPM) solve a singular H: a feasible
    point with a zero dual residual (the minimiser is not unique, the optimal value is)."""
    qp = singular_qp()
    sol = make_backend(spec).solve(qp)
    r = residuals(qp, sol.x, sol.z, sol.z_box)
    assert sol.status is Status.SOLVED and r.primal < 1e-8 and r.dual < 1e-6


@pytest.mark.parametrize(
    "spec",
    ["daqp:max_iter=1,warm_start=false", "daqp:max_iter=1,c_api=false", "piqp:max_iter=1"],
)
def test_iteration_limit(spec: str) -> None:
    qps, _, _ = qp_set("points")
    statuses = {make_backend(spec).solve(qp).status for qp in qps}
    assert Status.MAX_ITER in statuses and statuses <= {Status.MAX_ITER, Status.SOLVED}


# ---- status maps, options, errors ------------------------------------------------------------


def test_daqp_status_map() -> None:
    """Every DAQP_EXIT_* flag of daqp 0.11 (2 soft optimal ... -8 unsupported) is mapped."""
    assert set(daqp_backend.STATUS) == {2, 1, -1, -2, -3, -4, -5, -6, -7, -8}
    assert daqp_backend.STATUS[1] is Status.SOLVED and daqp_backend.STATUS[-1] is Status.INFEASIBLE
    assert all(isinstance(s, Status) for s in daqp_backend.STATUS.values())


def test_piqp_status_map() -> None:
    import piqp

    assert set(piqp_backend.STATUS) == set(piqp.Status.__members__)
    assert piqp_backend.STATUS["PIQP_SOLVED"] is Status.SOLVED


def test_quadprog_status_map() -> None:
    """quadprog's two ValueError messages, raised for real, are the keys of the map."""
    quadprog = pytest.importorskip("quadprog")
    cases = {
        Status.INFEASIBLE: (np.eye(1), np.zeros(1), np.array([[1.0, -1.0]]), np.array([1.0, 1.0])),
        Status.FAILED: (np.zeros((1, 1)), np.zeros(1), np.array([[1.0]]), np.array([0.0])),
    }
    for status, args in cases.items():
        with pytest.raises(ValueError) as error:
            quadprog.solve_qp(*args)
        assert quadprog_backend.STATUS[str(error.value)] is status


def test_options() -> None:
    daqp = {"eps", "warm_start", "max_iter", "structured", "c_api", "groups"}
    assert set(REGISTRY["daqp"].options) == daqp
    assert set(REGISTRY["quadprog"].options) == set()
    assert set(REGISTRY["piqp"].options) == {"eps", "sparse", "max_iter"}
    assert set(REGISTRY["qpsolvers-naive"].options) == {"solver"}
    assert REGISTRY["qpsolvers-naive"].reports_duals is False
    for solver in qpsolvers.available_solvers:
        cls = make_qpsolvers_backend(solver)
        assert cls is make_qpsolvers_backend(solver) and cls.name == f"qpsolvers:{solver}"
        assert ("eps" in cls.options) == (solver != "quadprog")
        both = solver in qpsolvers.sparse_solvers and solver in qpsolvers.dense_solvers
        assert ("sparse" in cls.options) == both
    assert make_backend("qpsolvers:osqp:eps=1e-3").spec == "qpsolvers:osqp:eps=0.001"


@pytest.mark.parametrize(
    ("spec", "listed"),
    [
        ("qpsolvers:nosuch", qpsolvers.available_solvers),
        ("qpsolvers-naive:solver=nosuch", qpsolvers.available_solvers),
        ("daqp:bogus=1", ["eps", "warm_start", "max_iter", "structured", "c_api"]),
        ("piqp:warm_start=true", ["eps", "sparse", "max_iter"]),
        ("quadprog:eps=1e-9", ["none"]),
        ("qpsolvers:quadprog:eps=1e-9", ["none"]),
        ("qpsolvers-naive:eps=1e-9", ["solver"]),
    ],
)
def test_errors_list_choices(spec: str, listed: list[str]) -> None:
    with pytest.raises(BackendError) as error:
        make_backend(spec)
    for name in listed:
        assert name in str(error.value)

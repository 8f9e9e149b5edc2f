"""The paper's network (eq. 26) where it lives: the discretised update against its equations
written out here, the substep rule with rho, and rho's effect on both modes.

Written out, one control step of the tracking mode from state (x, lam):
    L    = max row sum of |[[H, G^T], [G, 0]]|          (the linear part's infinity norm)
    nsub = ceil(k0 dt max(1, rho L)),  a = k0 dt / nsub  (so nsub a = k0 dt: dt of network time)
    repeat nsub times:
        x   <- x + a (clip(x - rho (H x + f + G^T lam), lb, ub) - x)
        lam <- lam + a (max(lam + rho (G x - h), 0) - lam)      (with the x just updated)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import contact_qps

from scara_qp import QP, load, simulate
from scara_qp.backends import make_backend
from scara_qp.backends.reference import reference_solve

DT = 1e-3


def written_out(qp: QP, x, lam, k0: float, rho: float, *, mutant: str = ""):
    """One tracking-mode step by the equations in the module docstring: (x, lam, nsub).
    mutant: 'half' (half the network time), 'old-x' (lam from the previous x) or 'no-clip'
    (no box projection), the kernel bugs the tests below must catch."""
    H, G = qp.H, qp.G
    K = np.block([[H, G.T], [G, np.zeros((qp.m, qp.m))]])
    L = np.abs(K).sum(axis=1).max()
    span = k0 * DT * (0.5 if mutant == "half" else 1.0)
    nsub = math.ceil(span * max(1.0, rho * L))
    a = span / nsub
    x, lam = x.copy(), lam.copy()
    for _ in range(nsub):
        y = x - rho * (H @ x + qp.f + G.T @ lam)
        new = x + a * ((y if mutant == "no-clip" else np.clip(y, qp.lb, qp.ub)) - x)
        used = x if mutant == "old-x" else new
        lam = lam + a * (np.maximum(lam + rho * (G @ used - qp.h), 0.0) - lam)
        x = new
    return x, lam, nsub


def start(qp: QP) -> tuple[np.ndarray, np.ndarray]:
    """A state the barrier acts on at once: x at the box-clipped unconstrained minimiser
    (which violates an active row of these QPs), lam = 0."""
    return np.clip(np.linalg.solve(qp.H, -qp.f), qp.lb, qp.ub), np.zeros(qp.m)


def _binding_qps() -> list[QP]:
    """Contact QPs whose minimiser has an active barrier row and a joint at its box bound."""
    out = []
    for qp in contact_qps("points", count=40, seed=3):
        ref = reference_solve(qp)
        row_active = qp.m and (ref.z > 1e-6).any()
        box_active = (np.abs(np.abs(ref.x) - qp.ub) < 1e-9).any()
        if row_active and box_active and (qp.G @ start(qp)[0] > qp.h).any():
            out.append(qp)
    assert len(out) >= 3, "the contact set must give QPs with rows and box bounds active"
    return out[:3]


QPS = _binding_qps()


@pytest.mark.parametrize("compiled", [True, False], ids=["numba", "numpy"])
@pytest.mark.parametrize("k0, rho", [(1e3, 1.0), (1e4, 1.0), (1e3, 100.0), (3e3, 0.1)])
def test_tracking_step_is_the_written_out_update(compiled: bool, k0: float, rho: float) -> None:
    """From a state the barrier acts on and then from the state it left (rows mapped by stable
    id), three steps of rnn equal the written-out update: substep count and size, lam from the
    new x, the box projection. A kernel that ran half the network time, updated lam with the
    old x or skipped the projection would leave other (x, lam)."""
    qp = QPS[0]
    net = make_backend(f"rnn:k0={k0},rho={rho},compiled={compiled}")
    net.start(DT)
    x, lam = start(qp)
    net._x, net._lam = x.copy(), np.zeros(qp.n_candidates)  # the state it starts the step from
    for _ in range(3):
        sol = net.solve(qp)
        x, lam, nsub = written_out(qp, x, lam, k0, rho)
        assert sol.iterations == nsub
        np.testing.assert_allclose(sol.x, x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sol.z, lam, rtol=0, atol=1e-12)
    assert (lam > 0).any()  # the barrier row is in the update (lam moved)


@pytest.mark.parametrize("mutant", ["half", "old-x", "no-clip"])
def test_written_out_update_tells_the_mutants_apart(mutant: str) -> None:
    """The reference itself separates each mutant from the true update by far more than the
    1e-12 the test above allows, on the same three steps (else that test could not fail)."""
    qp = QPS[1]
    true = mut = start(qp)
    for _ in range(3):
        true = written_out(qp, *true[:2], 1e3, 1.0)
        mut = written_out(qp, *mut[:2], 1e3, 1.0, mutant=mutant)
    assert max(np.abs(true[0] - mut[0]).max(), np.abs(true[1] - mut[1]).max()) > 1e-6


@pytest.mark.parametrize("rho", [0.1, 1.0, 100.0])
def test_substep_rule_accounts_for_rho(rho: float) -> None:
    """nsub = ceil(k0 dt max(1, rho L)): the substep a = k0 dt / nsub never exceeds
    min(1, 1 / (rho L)); work_per_step (sweep budgets) is the same rule with L taken as 1."""
    for qp in QPS:
        net = make_backend(f"rnn:k0=1e4,rho={rho}")
        net.start(DT)
        sol = net.solve(qp)
        K = np.block([[qp.H, qp.G.T], [qp.G, np.zeros((qp.m, qp.m))]])
        L = np.abs(K).sum(axis=1).max()
        a = 1e4 * DT / sol.iterations
        assert a <= min(1.0, 1.0 / (rho * L)) * (1 + 1e-12)
        assert sol.iterations == math.ceil(1e4 * DT * max(1.0, rho * L))
        assert net.work_per_step(DT) == max(1.0, 1e4 * DT * max(1.0, rho))


@pytest.mark.parametrize("rho", [0.1, 1.0, 100.0])
def test_converged_answer_does_not_depend_on_rho(rho: float) -> None:
    """Equilibria are the KKT points whatever rho: rnn-converged gives the QP's minimiser
    (the reference's) for every rho, on QPs with rows and box bounds active."""
    for qp in QPS:
        sol = make_backend(f"rnn-converged:rho={rho},eps=1e-9").solve(qp)
        assert sol.status == "solved"
        np.testing.assert_allclose(sol.x, reference_solve(qp).x, rtol=0, atol=1e-6)


def test_tracking_answer_depends_on_rho() -> None:
    """Tracking mode runs a fixed network time per step, so rho (which speeds the network up)
    changes where it is after one step from rest: with rho = 100 nearer the minimiser."""
    qp = QPS[2]
    star = reference_solve(qp).x
    out = {}
    for rho in (1.0, 100.0):
        net = make_backend(f"rnn:k0=1e3,rho={rho}")
        net.start(DT)
        out[rho] = net.solve(qp).x
    assert np.abs(out[1.0] - out[100.0]).max() > 1e-2
    assert np.abs(out[100.0] - star).max() < 0.5 * np.abs(out[1.0] - star).max()


@pytest.mark.parametrize("rho", [0.1, 1.0, 100.0])
def test_stability_rule_holds_over_a_long_run(rho: float) -> None:
    """2000 / min(rho, 1) steps of the same QP at k0 = 1e3 (rho scales the network's speed):
    the state stays finite and in the box and ends at the QP's minimiser: the substep rule
    never lets it diverge."""
    qp = QPS[0]
    net = make_backend(f"rnn:k0=1e3,rho={rho}")
    net.start(DT)
    for _ in range(round(2000 / min(rho, 1.0))):
        sol = net.solve(qp)
        assert np.isfinite(sol.x).all() and np.isfinite(sol.z).all()
        assert (sol.x >= qp.lb - 1e-12).all() and (sol.x <= qp.ub + 1e-12).all()
    np.testing.assert_allclose(sol.x, reference_solve(qp).x, rtol=0, atol=1e-5)


@pytest.mark.parametrize("rho", [0.1, 100.0])
def test_closed_loop_with_rho_stays_finite(rho: float) -> None:
    """The first 3 s of paper-encounter (the middle arm meets the right one: the barrier is
    active on some steps) with rho far from 1: every command finite, no fallback."""
    sc = load("paper-encounter", ["duration=3.0"])
    trace = simulate(sc, make_backend(f"rnn:k0=1e3,rho={rho}"))
    assert (trace.active > 0).any()
    assert np.isfinite(trace.dq).all() and (trace.fallback == 0).all()


def _asymmetric(qp: QP) -> QP:
    """qp with its lower bound moved to -0.01 ub: a kernel that projected on [-ub, ub] (every
    builder box is symmetric) gives other answers on it."""
    return replace(qp, lb=-0.01 * qp.ub)


@pytest.mark.parametrize("compiled", [True, False], ids=["numba", "numpy"])
def test_an_asymmetric_box_is_projected_on_its_own_bounds(compiled: bool) -> None:
    """Tracking steps and the converged answer on a box with lb != -ub: the written-out update
    and the reference's minimiser, which sits on the lower bound (where [-ub, ub] differs)."""
    qp = _asymmetric(QPS[0])
    star = reference_solve(qp).x
    assert (np.abs(star - qp.lb) < 1e-9).any()  # the lower bound binds: the case that tells
    net = make_backend(f"rnn:k0=1e3,compiled={compiled}")
    net.start(DT)
    x, lam = np.zeros(qp.n), np.zeros(qp.m)
    for _ in range(3):
        sol = net.solve(qp)
        x, lam, _ = written_out(qp, x, lam, 1e3, 1.0)
        np.testing.assert_allclose(sol.x, x, rtol=0, atol=1e-12)
    converged = make_backend(f"rnn-converged:eps=1e-9,compiled={compiled}").solve(qp)
    assert converged.status == "solved"
    np.testing.assert_allclose(converged.x, star, rtol=0, atol=1e-6)


def _without_rows(qp: QP, keep: np.ndarray) -> QP:
    """qp with only the rows `keep` (their stable ids kept): the rows after a culled one move
    up a position."""
    return replace(qp, values=qp.values[keep], columns=qp.columns[keep], index=qp.index[:, keep],
                   h=qp.h[keep])  # fmt: skip


def test_multipliers_follow_the_stable_row_id_when_rows_shift() -> None:
    """After three steps of a QP, the next QP lacks its first row (culled): the network goes on
    from each remaining row's own multiplier (by row id), not from the one at its position."""
    qp = QPS[0]
    net = make_backend("rnn:k0=1e3")
    net.start(DT)
    for _ in range(3):
        sol = net.solve(qp)
    keep = np.arange(1, qp.m)
    assert np.abs(sol.z[keep] - sol.z[:-1]).max() > 1e-3  # by position would differ
    shifted = _without_rows(qp, keep)
    x, lam, _ = written_out(shifted, sol.x, sol.z[keep], 1e3, 1.0)
    after = net.solve(shifted)
    np.testing.assert_allclose(after.x, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(after.z, lam, rtol=0, atol=1e-12)


def test_converged_mode_never_says_solved_unchecked() -> None:
    """max_iter below the check interval: the residual is never checked, so the answer is
    max_iter, however good; checked at every iteration the same QP is solved."""
    qp = QPS[0]
    unchecked = make_backend("rnn-converged:max_iter=5,check=10").solve(qp)
    assert unchecked.status == "max_iter" and unchecked.iterations == 5
    assert make_backend("rnn-converged:check=1").solve(qp).status == "solved"

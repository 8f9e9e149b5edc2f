"""The fallback's answer, not only its count: the slack-relaxed QP of backends.fallback against
independent solves (quadprog for the QPs, HiGHS through scipy for the least slack).

With one slack s >= 0 on every barrier row and the penalty P(s) = W2 s^2 / 2 + W1 s:
- feasible QP: (x*, s = 0) is the relaxed minimiser exactly when the QP's multipliers sum to at
  most W1 (the s-part of the KKT conditions at s = 0: W1 - sum z = z_s >= 0), so the relaxed x
  must be the QP's minimiser x* on such QPs (checked on QPs with an active barrier row);
- infeasible QP: let s_min be the least slack any x in the box needs (an LP) and J_min the least
  objective among the x that need only s_min. The relaxed answer (x, s) beats (x_min, s_min), so
  P(s) - P(s_min) <= J_min - J(x), and P(s) - P(s_min) >= (W1 + W2 s_min)(s - s_min) (P convex):
  s_min <= s <= s_min + (J_min - J(x)) / (W1 + W2 s_min), s = max(G x - h)+.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import quadprog
from conftest import contact_qps
from scipy.optimize import linprog

from scara_qp import QP
from scara_qp.backends import fallback
from scara_qp.backends.fallback import relaxed_solve


def qp_solve(qp: QP, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x*, z* of min 1/2 x'Hx + f'x s.t. G x <= h, lb <= x <= ub, by quadprog (dual active set)."""
    n, m = qp.n, qp.m
    C = np.vstack([-qp.G, np.eye(n), -np.eye(n)]).T
    b = np.concatenate([-h, qp.lb, -qp.ub])
    x, *_, multipliers, _ = quadprog.solve_qp(qp.H, -qp.f, C, b, 0)
    return x, multipliers[:m]


def objective(qp: QP, x: np.ndarray) -> float:
    return float(0.5 * x @ qp.H @ x + qp.f @ x)


def least_slack(qp: QP) -> float:
    """min s over x in the box, s >= 0, G x - s <= h (an LP, HiGHS)."""
    n, m = qp.n, qp.m
    res = linprog(
        np.r_[np.zeros(n), 1.0],
        A_ub=np.hstack([qp.G, -np.ones((m, 1))]),
        b_ub=qp.h,
        bounds=[*zip(qp.lb, qp.ub, strict=True), (0, None)],
        method="highs",
    )
    assert res.status == 0
    return float(res.x[-1])


def slack_of(qp: QP, x: np.ndarray) -> float:
    return max(float(np.max(qp.G @ x - qp.h)), 0.0)


@pytest.fixture(scope="module")
def active_qps() -> list[tuple[QP, np.ndarray]]:
    """Feasible builder QPs (capsules, near contact) whose minimiser has an active barrier row,
    with that minimiser."""
    out = []
    for qp in contact_qps("capsules", count=40, seed=3):
        if qp.m == 0:
            continue
        x, z = qp_solve(qp, qp.h)
        if z.max() > 1e-6 and z.sum() < 500.0:  # below W1 = 1e3: the exact-penalty regime
            out.append((qp, x))
    return out


def feasible_error(qp: QP, x_star: np.ndarray) -> float:
    x = relaxed_solve(qp)
    assert x is not None
    return float(np.abs(x - x_star).max())


def test_on_feasible_qps_with_an_active_row_the_relaxed_solve_is_the_minimiser(
    active_qps: list[tuple[QP, np.ndarray]],
) -> None:
    assert len(active_qps) >= 5
    for qp, x_star in active_qps:
        assert feasible_error(qp, x_star) < 1e-5  # Clarabel's default tolerances: ~1e-6
        assert np.max(qp.G @ x_star - qp.h) > -1e-9  # the row is active at x*
        assert qp_solve(qp, qp.h)[1].sum() < fallback.W1  # the regime the claim holds in


def infeasible(qp: QP, depth: float) -> QP:
    """qp with its two rows of largest coefficients bounded below what any x in the box gives:
    h_i = -(1 + depth) max |G_i x| over the box, so each needs a slack >= depth max |G_i x|."""
    reach = np.abs(qp.G) @ qp.ub
    h = qp.h.copy()
    rows = np.argsort(reach)[-2:]
    h[rows] = -(1.0 + depth) * reach[rows]
    return dataclasses.replace(qp, h=h)


@pytest.mark.parametrize("depth", [0.3, 1.0, 3.0])
def test_on_infeasible_qps_the_slack_is_as_small_as_the_penalty_implies(
    active_qps: list[tuple[QP, np.ndarray]], depth: float
) -> None:
    for qp, _ in active_qps[:5]:
        bad = infeasible(qp, depth)
        s_min = least_slack(bad)
        assert s_min > 1e-3  # really infeasible
        x_min, _ = qp_solve(bad, bad.h + s_min + 1e-12)
        x = relaxed_solve(bad)
        assert x is not None and (bad.lb - 1e-12 <= x).all() and (x <= bad.ub + 1e-12).all()
        s = slack_of(bad, x)
        bound = (objective(bad, x_min) - objective(bad, x)) / (fallback.W1 + fallback.W2 * s_min)
        assert s_min - 1e-7 <= s <= s_min + max(bound, 0.0) + 1e-7, (s, s_min, bound)


def test_a_flipped_slack_penalty_fails_these_checks(
    active_qps: list[tuple[QP, np.ndarray]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """With W1 -> -W1 the slack is rewarded: the relaxed answer leaves the minimiser."""
    monkeypatch.setattr(fallback, "W1", -fallback.W1)
    errors = [feasible_error(qp, x_star) for qp, x_star in active_qps]
    assert max(errors) > 1e-3

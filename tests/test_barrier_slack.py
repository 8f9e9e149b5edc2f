"""A loose solver's row violation in length units (metrics.barrier_slack) against finite
differences of the barrier of every critical-point pair, computed here from the trace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scara_qp import make_backend, simulate, summarize
from scara_qp.model import scenario
from scara_qp.simulation.metrics import barrier_slack

TAU = 1e-6  # [s] central-difference step of the points' velocities


def _points(sc, q: np.ndarray) -> np.ndarray:
    """(N, 3, 2) critical points, written out here."""
    b, l1, l2 = sc.arms.bases, sc.arms.links[:, 0], sc.arms.links[:, 1]
    p1 = b + l1[:, None] * np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], axis=1)
    a = q[:, 0] + q[:, 1]
    p2 = p1 + l2[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.stack([b, p1, p2], axis=1)


def _slack(sc, q: np.ndarray, dq: np.ndarray) -> float:
    """max over pairs of D - D', D'^2 = |d|^2 + 2 (dh/dt) / k1 the clearance whose barrier
    condition dh'/dt >= -k1 h' the command meets with equality (0 where it meets D's)."""
    now = _points(sc, q)
    step = TAU * dq.reshape(-1, 2)
    velocity = (_points(sc, q + step) - _points(sc, q - step)) / (2 * TAU)
    D, k1, worst = sc.d0, sc.gain, 0.0
    for i in range(sc.n_robots):
        for j in range(i + 1, sc.n_robots):
            for a in range(3):
                for b in range(3):
                    if a == b == 0:
                        continue
                    d = now[i, a] - now[j, b]
                    h0 = 0.5 * d @ d
                    rate = d @ (velocity[i, a] - velocity[j, b])  # d(|d|^2 / 2)/dt
                    if rate + k1 * (h0 - 0.5 * D * D) < 0:  # the row is violated
                        shifted = 2 * h0 + 2 * rate / k1
                        worst = max(worst, D - math.sqrt(max(shifted, 0.0)))
    return worst


@pytest.mark.parametrize("rows", ["paper", "unit"])
def test_slack_is_the_clearance_the_command_gives_up(rows: str) -> None:
    sc = scenario.load("paper-encounter", [f'safety.rows="{rows}"', "duration=4.0"])
    trace = simulate(sc, make_backend("osqp:eps=0.01"))
    slack = barrier_slack(trace)
    steps = np.flatnonzero(slack > 0)
    assert len(steps) > 20 and slack.max() > 1e-8  # the loose tolerance shows
    for k in steps[:: max(1, len(steps) // 40)]:
        assert slack[k] == pytest.approx(_slack(sc, trace.q[k], trace.dq[k]), rel=1e-3, abs=1e-10)
    assert summarize(trace)["barrier_slack_max"] == slack.max()


def test_exact_answers_give_no_slack() -> None:
    sc = scenario.load("paper-encounter", ["duration=4.0"])
    assert barrier_slack(simulate(sc, make_backend("daqp"))).max() == 0.0

"""Closed-loop behaviour of every backend on the paper's scenarios (issue: backends + simulator)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from scara_qp import Trace, simulate, summarize
from scara_qp.backends import REGISTRY, available, make_backend
from scara_qp.model import scenario
from scara_qp.simulation.metrics import per_robot_tracking
from scara_qp.simulation.outputs import trace_csv

BACKENDS = available()
EXACT = [b for b in BACKENDS if REGISTRY[b].exact]


@cache
def run(spec: str, backend: str, model: str = "points", extra: tuple[str, ...] = ()) -> Trace:
    sc = scenario.load(spec, list(extra), model=model)
    return simulate(sc, make_backend(backend))


@pytest.mark.parametrize("backend", BACKENDS)
def test_paper_free_tracks_without_active_barriers(backend: str) -> None:
    tr = run("paper-free", backend)
    m = summarize(tr)
    assert m["tracking_final_max"] < 5e-3
    assert tr.active.max() == 0  # no barrier row is ever active
    assert m["fallbacks"] == 0
    # the paper reports a final minimum point distance of about 0.2 m
    assert 0.15 < tr.min_point_distance[-1] < 0.25


@pytest.mark.parametrize("backend", EXACT)
def test_paper_encounter_points_keeps_d0(backend: str) -> None:
    tr = run("paper-encounter", backend)
    d0 = tr.scenario.d0
    worst = d0 - tr.min_point_distance.min()
    assert worst <= 1e-4, f"worst Euler dip {worst:.2e} m below d0"
    assert tr.active.max() > 0  # the encounter binds
    e = tr.tracking_error[1000:]  # after the initial transient
    middle, others = e[:, 1].max(), e[:, [0, 2]].max()
    assert others < 5e-3
    assert middle > 5 * others  # the middle robot deviates, the others track


@pytest.mark.parametrize("backend", EXACT)
def test_paper_encounter_capsules_keeps_link_clearance(backend: str) -> None:
    tr = run("paper-encounter", backend, "capsules")
    assert tr.min_link_clearance.min() >= tr.scenario.d0 - 1e-4
    assert summarize(tr)["fallbacks"] == 0


def test_rnn_small_gain_converges_slower() -> None:
    """The paper's Fig. 5: k0 = 1e3 has a larger transient error than k0 = 1e5."""
    slow, fast = run("paper-free", "rnn:k0=1000.0"), run("paper-free", "rnn")
    e_slow, e_fast = slow.tracking_error.max(axis=1), fast.tracking_error.max(axis=1)
    window = slice(0, 1000)  # the first second
    assert e_slow[window].mean() > 2 * e_fast[window].mean()
    # both end up tracking
    assert per_robot_tracking(fast)["tracking_final_max"] < [5e-3] * 3


@pytest.mark.parametrize("backend", ["daqp", "rnn", "osqp"])
def test_same_run_gives_identical_trace_csv(backend: str) -> None:
    sc = scenario.load("paper-encounter", ["duration=0.5"])
    a = trace_csv(simulate(sc, make_backend(backend)))
    b = trace_csv(simulate(sc, make_backend(backend)))
    assert a == b


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_start_is_pushed_out(backend: str) -> None:
    """Two robots start inside d0 (q0 given, allow_unsafe_start): the run finishes, the
    fallback is counted, and the pair ends outside d0 instead of staying locked in."""
    extra = (
        "safety.allow_unsafe_start=true",
        "duration=1.0",
        # robot 1's end effector starts 1 cm from robot 2's base (d0 = 3 cm)
        "robots.1.q0=[-0.42702, 0.94715]",
        "control.qdot_max=0.5",
    )
    tr = run("paper-encounter", backend, "points", extra)
    assert tr.min_point_distance[0] < tr.scenario.d0
    assert np.isfinite(tr.q).all() and np.isfinite(tr.dq).all()
    assert tr.min_point_distance[-1] >= tr.scenario.d0 - 1e-4
    first = np.argmax(tr.min_point_distance >= tr.scenario.d0)
    assert 0 < first < tr.n_steps  # it got out, and it took some steps


def test_advance_applies_clipped_command_and_records() -> None:
    """simulate's compiled step end against numpy: clip to the box, explicit Euler into the next
    row, the end effectors, the two distances; nothing written for a non-finite or mis-sized x,
    no row past the last."""
    from scara_qp.model.clearance import metric_pairs, min_distances, pair_gaps
    from scara_qp.simulation.step import advance

    sc = scenario.load("paper-encounter")
    pose, pairs = sc.arms.forward(sc.q0), metric_pairs(sc.arms)
    pairs = (pairs, pair_gaps(sc.arms, pairs))
    lb, ub, S, n = -sc.qdot_max, sc.qdot_max, 3, sc.q0.size
    x = np.random.default_rng(3).normal(scale=2.0, size=n)
    assert (np.abs(x) > ub).any()
    logs = [np.zeros((S, *sc.q0.shape)), np.zeros((S, n)), np.zeros((S, *sc.q0.shape))]
    logs[0][1] = sc.q0
    ok, d_point, d_link = advance(x, lb, ub, sc.dt, pose.points, *pairs, 1, *logs)
    clipped = np.clip(x, lb, ub)
    assert ok and np.array_equal(logs[1][1], clipped)
    np.testing.assert_array_equal(logs[0][2], sc.q0 + sc.dt * clipped.reshape(-1, 2))
    np.testing.assert_array_equal(logs[2][1], pose.end_effector)
    expected = min_distances(pose, pairs[0], 0.0)
    assert (d_point, d_link) == expected
    before = [a.copy() for a in logs]
    for bad in (np.where(np.arange(n) == 2, np.nan, x), np.full(n, np.inf), x[:-1]):
        assert advance(bad, lb, ub, sc.dt, pose.points, *pairs, 0, *logs)[0] is False
    assert all(np.array_equal(a, b) for a, b in zip(logs, before, strict=True))
    ok, *_ = advance(x, lb, ub, sc.dt, pose.points, *pairs, S - 1, *logs)  # the last step
    assert ok and np.array_equal(logs[0], before[0])


def test_the_reference_path_is_recorded_at_each_steps_own_time() -> None:
    """trace.ref[k] is r_d(k dt), written out for paper-encounter's circles (c + r u(phase
    +- 2 pi t / T), + for ccw); the arms start on their paths (q0 by inverse kinematics of
    r_d(0)), so step 0's tracking error is 0. A path recorded a step late would be off by the
    distance one step moves (about 0.15 mm)."""
    sc = scenario.load("paper-encounter", ["duration=0.02"])
    tr = simulate(sc, make_backend("daqp"))
    raw = scenario.read("paper-encounter")[0]
    for i, robot in enumerate(raw["robots"]):
        p = robot["trajectory"]
        turn = 1 if p["direction"] == "ccw" else -1
        angle = p["phase"] + turn * 2 * np.pi * tr.t / p["period"]
        want = np.array(p["center"]) + p["radius"] * np.stack([np.cos(angle), np.sin(angle)], 1)
        np.testing.assert_allclose(tr.ref[:, i], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.t, np.arange(tr.n_steps) * sc.dt, rtol=0, atol=1e-15)
    assert tr.tracking_error[0].max() < 1e-9

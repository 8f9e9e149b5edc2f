"""Metrics against hand-computed traces, clearance against hand geometry, KKT residuals against
a hand QP, and the harness's success rule and shifted geometric mean (DESIGN.md, Metrics)."""

from __future__ import annotations

import dataclasses
import json
import math
from functools import cache

import numpy as np
import pytest

from scara_qp import QP, Trace
from scara_qp.backends.kkt import constraint_violation, residuals
from scara_qp.model import Arms, scenario
from scara_qp.model.clearance import metric_pairs, min_distances, pair_distances
from scara_qp.simulation import metrics
from scara_qp.simulation.simulate import FALLBACKS
from scara_qp.study import harness

D0 = 0.03  # paper-free's safety.d0


@cache
def _scenario() -> scenario.Scenario:
    return scenario.load("paper-free", ["duration=0.01"])


def make_trace(S: int = 10, **fields: np.ndarray) -> Trace:
    """A Trace of S steps of paper-free (3 robots): zero tracking error, comfortable distances,
    every step solved without fallback; `fields` replace any of these."""
    sc = _scenario()
    N = sc.n_robots
    t = np.arange(S) * sc.dt
    base = {
        "scenario": sc,
        "backend": "hand",
        "t": t,
        "q": np.zeros((S, N, 2)),
        "dq": np.zeros((S, 2 * N)),
        "ee": np.zeros((S, N, 2)),
        "ref": np.zeros((S, N, 2)),
        "build_ns": np.full(S, 1000, dtype=np.int64),
        "solve_ns": np.full(S, 2000, dtype=np.int64),
        "step_ns": np.full(S, 4000, dtype=np.int64),
        "solver_time": np.full(S, 1e-6),
        "status": np.array(["solved"] * S, dtype=object),
        "fallback": np.zeros(S, dtype=np.int64),
        "iterations": np.full(S, 3, dtype=np.int64),
        "rows": np.full(S, 24, dtype=np.int64),
        "active": np.zeros(S, dtype=np.int64),
        "min_point_distance": np.full(S, 0.2),
        "min_link_clearance": np.full(S, 0.2),
        "max_violation": np.zeros(S),
        "max_multiplier": np.zeros(S),
        "primal": np.zeros(S),
        "dual": np.zeros(S),
        "gap": np.zeros(S),
        "opt_error": np.zeros(S),
    }
    unknown = set(fields) - set(base)
    assert not unknown, unknown
    return Trace(**(base | fields))


def test_make_trace_fills_every_field() -> None:
    names = {f.name for f in dataclasses.fields(Trace)} - {"qps"}
    tr = make_trace()
    assert names <= set(vars(tr))
    assert tr.n_steps == 10


# ---- tracking ---------------------------------------------------------------------------------

# e[k, i] = ||ee - ref|| [m] for S = 10 steps and 3 robots: 0.01 everywhere except three cells.
# The overall max 0.05 is at step 3; 0.03 at step 7 lies just before the final 20% (steps 8, 9),
# whose max is 0.02 at step 8, robot 1.
E = np.full((10, 3), 0.01)
E[3, 0], E[7, 0], E[8, 1] = 0.05, 0.03, 0.02


def tracking_trace() -> Trace:
    """ee - ref along (3, 4)/5 so that each error is E exactly, with a nonzero reference."""
    rng = np.random.default_rng(1)
    ref = rng.uniform(-0.5, 0.5, (10, 3, 2))
    ee = ref + E[..., None] * np.array([0.6, -0.8])
    return make_trace(ee=ee, ref=ref)


def test_tracking_error_is_per_robot_norm() -> None:
    np.testing.assert_allclose(tracking_trace().tracking_error, E, rtol=1e-12, atol=1e-15)


def test_tracking_rms_max_and_final_window() -> None:
    m = metrics.tracking(tracking_trace())
    # 27 cells of 0.01 and 0.05, 0.03, 0.02: (27 + 25 + 9 + 4) 1e-4 / 30 cells
    assert m["tracking_rms"] == pytest.approx(math.sqrt(65e-4 / 30), rel=1e-12)
    assert m["tracking_max"] == pytest.approx(0.05, rel=1e-12)
    # the final 20% of 10 steps is the last 2 steps: step 7's 0.03 is outside it
    assert m["tracking_final_max"] == pytest.approx(0.02, rel=1e-12)


@pytest.mark.parametrize(("S", "tail"), [(5, 1), (7, 2), (10, 2), (15, 3), (100, 20)])
def test_tracking_final_window_length(S: int, tail: int) -> None:
    """Only an error in the last `tail` steps counts for tracking_final_max."""
    e = np.zeros((S, 3))
    e[S - tail, 2] = 0.004  # first step of the window
    e[S - tail - 1, 0] = 0.009  # last step before it
    tr = make_trace(S, ee=np.stack([e, np.zeros_like(e)], axis=-1))
    assert metrics.tracking(tr)["tracking_final_max"] == pytest.approx(0.004)
    assert metrics.tracking(tr)["tracking_max"] == pytest.approx(0.009)


def test_per_robot_tracking() -> None:
    pr = metrics.per_robot_tracking(tracking_trace())
    hand_rms = [
        math.sqrt((8 * 1e-4 + 25e-4 + 9e-4) / 10),
        math.sqrt((9 * 1e-4 + 4e-4) / 10),
        0.01,
    ]
    np.testing.assert_allclose(pr["tracking_rms"], hand_rms, rtol=1e-12)
    np.testing.assert_allclose(pr["tracking_final_max"], [0.01, 0.02, 0.01], rtol=1e-12)


# ---- safety -----------------------------------------------------------------------------------


def test_safety_counts_steps_below_d0_and_depth() -> None:
    link = np.array([0.05, 0.04, 0.02, 0.01, D0, 0.035, 0.1, 0.1, 0.029, 0.2])
    point = np.array([0.2, 0.1, 0.08, 0.031, 0.05, 0.05, 0.3, 0.3, 0.3, 0.3])
    m = metrics.safety(make_trace(min_link_clearance=link, min_point_distance=point))
    assert m["min_link_clearance"] == 0.01
    assert m["link_violations"] == 3  # 0.02, 0.01, 0.029; exactly d0 is not below it
    assert m["link_violation_fraction"] == pytest.approx(0.3)
    assert m["link_violation_depth"] == pytest.approx(D0 - 0.01)
    assert m["min_point_distance"] == 0.031
    assert m["point_violations"] == 0
    assert m["point_violation_fraction"] == 0.0
    assert m["point_violation_depth"] == 0.0


def test_safety_negative_clearance_is_penetration_depth() -> None:
    link = np.full(10, 0.1)
    link[4] = -0.002  # links overlap by 2 mm
    m = metrics.safety(make_trace(min_link_clearance=link))
    assert m["link_violations"] == 1
    assert m["link_violation_depth"] == pytest.approx(D0 + 0.002)


# ---- solution quality -------------------------------------------------------------------------


def test_solution_quality_max_and_median_ignore_nan() -> None:
    viol = np.zeros(10)
    viol[6] = 3e-7
    primal = np.array([1e-9, 2e-9, np.nan, 4e-9, 5e-9, 1e-9, 1e-9, 1e-9, 1e-9, 8e-9])
    dual = np.full(10, np.nan)  # a backend without duals
    gap = np.arange(10.0) * 1e-10
    m = metrics.solution_quality(
        make_trace(max_violation=viol, primal=primal, dual=dual, gap=gap, opt_error=dual.copy())
    )
    assert m["max_constraint_violation"] == 3e-7
    finite = primal[np.isfinite(primal)]
    assert m["primal_max"] == 8e-9
    assert m["primal_median"] == pytest.approx(np.median(finite))
    assert m["primal_median"] == pytest.approx(1e-9)  # 9 values: five of 1e-9
    assert math.isnan(m["dual_max"]) and math.isnan(m["dual_median"])
    assert m["gap_max"] == pytest.approx(9e-10)
    assert m["gap_median"] == pytest.approx(4.5e-10)
    # the reference was off: no optimality error
    assert math.isnan(m["opt_error_max"]) and math.isnan(m["opt_error_median"])


def test_opt_error_with_reference_on() -> None:
    opt = np.array([0.0, 1e-12, 3e-10, 2e-12, 0.0, 0.0, 5e-11, 0.0, 0.0, 0.0])
    m = metrics.solution_quality(make_trace(opt_error=opt))
    assert m["opt_error_max"] == 3e-10
    assert m["opt_error_median"] == 0.0


# ---- timing -----------------------------------------------------------------------------------


def timing_trace(S: int = 40) -> tuple[Trace, dict[str, np.ndarray]]:
    """Random post-warm-up times; the warm-up steps are 1000x slower, so counting any of them
    changes every statistic."""
    rng = np.random.default_rng(7)
    w = metrics.WARMUP_STEPS
    ns = {}
    for key, scale in (("build", 3e3), ("solve", 2e4), ("step", 5e4)):
        v = rng.integers(scale, 3 * scale, S)
        v[:w] = 1000 * scale
        ns[key] = v.astype(np.int64)
    solver = rng.uniform(1e-6, 9e-6, S)
    solver[:w] = 1.0
    solver[w + 3] = np.nan  # one step without a reported time
    tr = make_trace(
        S, build_ns=ns["build"], solve_ns=ns["solve"], step_ns=ns["step"], solver_time=solver
    )
    return tr, ns | {"solver": solver}


def test_timing_skips_warmup_and_matches_numpy() -> None:
    tr, ns = timing_trace()
    w = metrics.WARMUP_STEPS
    assert w >= 1
    m = metrics.timing(tr)
    assert m["warmup_steps"] == w
    for key in ("build", "solve", "step"):
        us = ns[key][w:] / 1e3
        assert m[f"{key}_us_median"] == pytest.approx(np.median(us), rel=1e-12)
        assert m[f"{key}_us_p95"] == pytest.approx(np.percentile(us, 95), rel=1e-12)
        assert m[f"{key}_us_max"] == pytest.approx(us.max(), rel=1e-12)
        assert m[f"{key}_us_max"] < 1000 * us.min()  # no warm-up step leaked in
    us = ns["solver"][w:] * 1e6
    us = us[np.isfinite(us)]
    assert m["solver_us_median"] == pytest.approx(np.median(us), rel=1e-12)
    assert m["solver_us_p95"] == pytest.approx(np.percentile(us, 95), rel=1e-12)
    assert m["solver_us_max"] == pytest.approx(us.max(), rel=1e-12)


def test_timing_without_solver_time_is_nan() -> None:
    tr = make_trace(40, solver_time=np.full(40, np.nan))
    m = metrics.timing(tr)
    for stat in ("median", "p95", "max"):
        assert math.isnan(m[f"solver_us_{stat}"])
    assert m["solve_us_median"] == 2.0  # 2000 ns


def test_timing_short_run_keeps_last_step() -> None:
    """A run shorter than the warm-up still reports its last step's time."""
    solve = np.array([9000, 9000, 9000, 5000], dtype=np.int64)
    m = metrics.timing(make_trace(4, solve_ns=solve))
    assert m["warmup_steps"] == 3
    assert m["solve_us_median"] == m["solve_us_max"] == 5.0


# ---- outcomes ---------------------------------------------------------------------------------


def test_outcomes_status_and_fallback_counts() -> None:
    status = np.array(
        ["solved"] * 6 + ["inaccurate", "max_iter", "max_iter", "failed"], dtype=object
    )
    fallback = np.array([0, 0, 0, 0, 0, 0, 0, 1, 1, 2])
    iterations = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 100])
    active = np.array([0, 0, 2, 1, 0, 0, 0, 3, 0, 0])
    mult = np.array([0.0, 0.0, 1.5, np.nan, 0.0, 0.0, 0.0, 7.25, 0.0, 0.0])
    m = metrics.outcomes(
        make_trace(
            status=status,
            fallback=fallback,
            iterations=iterations,
            active=active,
            max_multiplier=mult,
        )
    )
    assert m["status_solved"] == 6
    assert m["status_inaccurate"] == 1
    assert m["status_max_iter"] == 2
    assert m["status_failed"] == 1
    assert "status_infeasible" not in m
    assert m["steps"] == 10
    assert m["fallbacks"] == 3
    assert FALLBACKS[1:] == ("relaxed", "stop")
    assert m["fallback_relaxed"] == 2
    assert m["fallback_stop"] == 1
    assert m["iterations_median"] == 5.5
    assert m["active_steps"] == 3
    assert m["max_multiplier"] == 7.25


def test_outcomes_all_nan_multipliers() -> None:
    m = metrics.outcomes(make_trace(max_multiplier=np.full(10, np.nan)))
    assert m["max_multiplier"] == 0.0
    assert m["fallbacks"] == 0 and m["fallback_relaxed"] == 0 and m["fallback_stop"] == 0


def test_summarize_is_flat_plain_numbers() -> None:
    m = metrics.summarize(tracking_trace())
    expected = {
        "tracking_rms",
        "tracking_max",
        "tracking_final_max",
        "min_point_distance",
        "min_link_clearance",
        "link_violations",
        "point_violations",
        "max_constraint_violation",
        "primal_max",
        "dual_max",
        "gap_max",
        "opt_error_max",
        "solve_us_median",
        "solve_us_p95",
        "solve_us_max",
        "step_us_median",
        "build_us_median",
        "solver_us_median",
        "fallbacks",
        "status_solved",
        "steps",
        "warmup_steps",
    }
    assert expected <= set(m)
    for k, v in m.items():
        assert type(v) in (int, float), (k, type(v))
    json.dumps(m)  # plain values only


# ---- clearance against hand geometry ----------------------------------------------------------


def crossing_arms() -> tuple[Arms, np.ndarray]:
    """Robot 0 at the origin stretched along +x: (0, 0), (0.3, 0), (0.55, 0). Robot 1 above it
    pointing down: (0.4, 0.6), (0.4, 0.3), (0.4, 0.05). Its forearm ends 0.05 m above robot 0's
    forearm; the nearest critical points are robot 0's elbow and robot 1's hand."""
    arms = Arms(np.array([[0.0, 0.0], [0.4, 0.6]]), np.array([[0.3, 0.25], [0.3, 0.25]]))
    q = np.array([[0.0, 0.0], [-np.pi / 2, 0.0]])
    return arms, q


def test_pair_distances_hand_geometry() -> None:
    arms, q = crossing_arms()
    pose = arms.forward(q)
    np.testing.assert_allclose(
        pose.points,
        [[[0, 0], [0.3, 0], [0.55, 0]], [[0.4, 0.6], [0.4, 0.3], [0.4, 0.05]]],
        atol=1e-15,
    )
    points, links = pair_distances(pose, np.array([[0, 1]]))
    A = np.array([[0, 0], [0.3, 0], [0.55, 0]])
    B = np.array([[0.4, 0.6], [0.4, 0.3], [0.4, 0.05]])
    hand_points = [np.hypot(*(A[a] - B[b])) for a in range(3) for b in range(3)]
    np.testing.assert_allclose(points[0], hand_points, atol=1e-14)
    # link pairs (a of robot 0, b of robot 1): (0,0), (0,1), (1,0), (1,1)
    hand_links = [np.hypot(0.1, 0.3), np.hypot(0.1, 0.05), 0.3, 0.05]
    np.testing.assert_allclose(links[0], hand_links, atol=1e-14)


def test_min_distances_hand_geometry() -> None:
    arms, q = crossing_arms()
    pairs = metric_pairs(arms)
    np.testing.assert_array_equal(pairs, [[0, 1]])
    d_min, clearance = min_distances(arms.forward(q), pairs, link_radius=0.01)
    assert d_min == pytest.approx(np.hypot(0.1, 0.05), abs=1e-14)
    # segment distance 0.05 minus two link radii: below the 0.0894 point distance
    assert clearance == pytest.approx(0.05 - 0.02, abs=1e-14)


@pytest.mark.parametrize("offset", [0.0, 0.05])
def test_min_distances_straight_arms_facing(offset: float) -> None:
    """Two stretched arms facing each other along x (collinear, then parallel 5 cm apart):
    hands at x = 0.55 and 0.65, so both distances are hypot(0.1, offset)."""
    arms = Arms(np.array([[0.0, 0.0], [1.2, offset]]), np.array([[0.3, 0.25], [0.3, 0.25]]))
    pose = arms.forward(np.array([[0.0, 0.0], [np.pi, 0.0]]))
    d_min, clearance = min_distances(pose, metric_pairs(arms), link_radius=0.02)
    assert d_min == pytest.approx(np.hypot(0.1, offset), abs=1e-12)
    assert clearance == pytest.approx(np.hypot(0.1, offset) - 0.04, abs=1e-12)


@pytest.mark.parametrize("name", ["grid-16", "line-32", "grid-64"])
def test_min_distances_pruned_scan_is_exact(name: str) -> None:
    """The gaps are lower bounds of each pair's distances, and the scan that stops on them
    returns the brute-force minima over every robot pair, on random configurations."""
    from scara_qp.model import scenario
    from scara_qp.model.clearance import pair_gaps

    sc = scenario.load(name)
    arms, rng = sc.arms, np.random.default_rng(11)
    pairs = metric_pairs(arms)
    gaps = pair_gaps(arms, pairs)
    assert np.all(np.diff(gaps) >= 0)
    every = np.stack(np.triu_indices(arms.n, k=1), axis=1)
    for _ in range(20):
        pose = arms.forward(sc.q0 + rng.uniform(-1.0, 1.0, size=sc.q0.shape))
        points, links = pair_distances(pose, every)
        brute = (points.min(), links.min() - 0.02)
        assert min_distances(pose, pairs, 0.01, gaps) == brute
        assert min_distances(pose, pairs, 0.01) == brute
        lower = (
            gaps[:, None]
            <= np.stack([points.min(1), links.min(1)], 1)[
                [np.flatnonzero((every == p).all(1))[0] for p in pairs]
            ]
        )
        assert lower.all()


def test_min_distances_single_robot_is_inf() -> None:
    arms = Arms(np.array([[0.0, 0.0]]), np.array([[0.3, 0.25]]))
    pose = arms.forward(np.zeros((1, 2)))
    assert min_distances(pose, metric_pairs(arms), 0.0) == (np.inf, np.inf)


# ---- KKT residuals on a hand QP ---------------------------------------------------------------


def hand_qp(with_row: bool = True) -> QP:
    """N = 2, n = 4: H = blockdiag([[2, 1], [1, 2]], [[3, 0], [0, 1]]), f = (1, -1, 0.5, 2);
    one barrier row x0 - x3 <= 0.5 (robot 0 column 0, robot 1 column 1); box
    lb = (-1, -2, -1, -1), ub = (1, 1, 2, 1)."""
    m = 1 if with_row else 0
    a_i, a_j = np.array([[1.0, 0.0]])[:m], np.array([[0.0, -1.0]])[:m]
    robot_i, robot_j = np.array([0])[:m], np.array([1])[:m]
    fields = {
        "H_blocks": np.array([[[2.0, 1.0], [1.0, 2.0]], [[3.0, 0.0], [0.0, 1.0]]]),
        "f": np.array([1.0, -1.0, 0.5, 2.0]),
        "index": np.array([[0], [1], [2], [2], [0]])[:, :m],
        "h": np.array([0.5])[:m],
        "lb": np.array([-1.0, -2.0, -1.0, -1.0]),
        "ub": np.array([1.0, 1.0, 2.0, 1.0]),
        "candidates": np.array([[0, 1]]),
    }
    two = np.arange(2)
    fields["values"] = np.concatenate([a_i, a_j], axis=1).reshape(m, 4)
    fields["columns"] = np.concatenate(
        [2 * robot_i[:, None] + two, 2 * robot_j[:, None] + two], axis=1
    ).reshape(m, 4)
    names = {f.name for f in dataclasses.fields(QP)}
    assert set(fields) == names, names ^ set(fields)
    return QP(**fields)


def test_hand_qp_dense_matrices() -> None:
    qp = hand_qp()
    np.testing.assert_array_equal(qp.G, [[1.0, 0.0, 0.0, -1.0]])
    np.testing.assert_array_equal(qp.H, [[2, 1, 0, 0], [1, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 1]])


@pytest.mark.parametrize(
    ("x", "violation"),
    [
        ([0.9, 0.0, 0.0, -0.1], 0.5),  # row: 1.0 - 0.5
        ([0.0, -2.3, 0.0, 0.0], 0.3),  # lb of x1 is -2
        ([0.0, 0.0, 2.25, 0.0], 0.25),  # ub of x2 is 2
        ([0.5, -1.5, 1.5, 0.2], 0.0),  # feasible
        ([0.5, -1.5, 1.5, 0.0], 0.0),  # row active: 0.5 - 0 = h
    ],
)
def test_constraint_violation_hand(x: list[float], violation: float) -> None:
    assert constraint_violation(hand_qp(), np.array(x)) == pytest.approx(violation, abs=1e-15)


def test_constraint_violation_without_rows() -> None:
    qp = hand_qp(with_row=False)
    assert qp.m == 0
    assert constraint_violation(qp, np.array([0.9, 0.0, 0.0, -0.1])) == 0.0
    assert constraint_violation(qp, np.array([0.0, 0.0, 2.25, 0.0])) == pytest.approx(0.25)


def test_residuals_hand() -> None:
    """At x = (0.5, -0.5, 0.2, 0.4), z = 0.7, z_box = (0.2, -0.4, 0, 0.3):
    H x = (0.5, -0.5, 0.6, 0.4); H x + f = (1.5, -1.5, 1.1, 2.4); G^T z = (0.7, 0, 0, -0.7);
    gradient = (2.4, -1.9, 1.1, 2.0) -> dual 2.4.
    gap = x'Hx 0.78 + f'x 1.9 + h z 0.35 + ub'z_ub (0.2 + 0.3) - lb'z_lb (-(-2) 0.4) = 4.33.
    G x = 0.1 <= 0.5 and the box holds: primal 0."""
    qp = hand_qp()
    res = residuals(
        qp, np.array([0.5, -0.5, 0.2, 0.4]), np.array([0.7]), np.array([0.2, -0.4, 0.0, 0.3])
    )
    assert res.primal == 0.0
    assert res.dual == pytest.approx(2.4, rel=1e-12)
    assert res.gap == pytest.approx(4.33, rel=1e-12)


def test_residuals_hand_infeasible_point() -> None:
    qp = hand_qp()
    res = residuals(qp, np.array([0.9, 0.0, 0.0, -0.1]), np.zeros(1), np.zeros(4))
    assert res.primal == pytest.approx(0.5)
    # gradient H x + f = (2.8, -0.1, 0.5, 1.9)
    assert res.dual == pytest.approx(2.8)
    # x'Hx = 0.9 * 1.8 + 0.1 * 0.1 = 1.63; f'x = 0.9 - 0.2 = 0.7
    assert res.gap == pytest.approx(2.33)


def test_residuals_vanish_at_the_optimum() -> None:
    """At the hand QP's optimum and duals (quadprog through qpsolvers, whose z_box sign
    convention is the same: z_ub - z_lb) every residual is ~0; a perturbed x is not."""
    import qpsolvers

    qp = hand_qp()
    problem = qpsolvers.Problem(P=qp.H, q=qp.f, G=qp.G, h=qp.h, lb=qp.lb, ub=qp.ub)
    sol = qpsolvers.solve_problem(problem, solver="quadprog")
    assert sol.found
    assert np.abs(sol.z_box).max() > 0.1  # the box binds at this optimum
    res = residuals(qp, sol.x, sol.z, sol.z_box)
    assert res.primal < 1e-12 and res.dual < 1e-12 and res.gap < 1e-12
    assert residuals(qp, sol.x + 1e-3, sol.z, sol.z_box).dual > 1e-3


def test_residuals_match_dense_formula() -> None:
    """residuals on random points equal the dense textbook formulas (qpbenchmark)."""
    qp = hand_qp()
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, z, zb = rng.normal(size=4), rng.uniform(0, 1, 1), rng.normal(size=4)
        res = residuals(qp, x, z, zb)
        grad = qp.H @ x + qp.f + qp.G.T @ z + zb
        gap = (
            x @ qp.H @ x
            + qp.f @ x
            + qp.h @ z
            + qp.ub @ np.maximum(zb, 0)
            + qp.lb @ np.minimum(zb, 0)
        )
        primal = max(
            np.max(qp.G @ x - qp.h, initial=0), np.max(qp.lb - x, initial=0), np.max(x - qp.ub)
        )
        assert res.dual == pytest.approx(np.abs(grad).max(), rel=1e-12)
        assert res.gap == pytest.approx(abs(gap), rel=1e-12)
        assert res.primal == pytest.approx(max(primal, 0.0), abs=1e-15)


# ---- harness ----------------------------------------------------------------------------------


def test_step_success_hand_trace() -> None:
    status = np.array(
        [
            "solved",
            "solved",
            "tracking",
            "inaccurate",
            "solved",
            "solved",
            "solved",
            "max_iter",
            "solved",
            "solved",
        ],
        dtype=object,
    )
    primal = np.array([0.0, 2e-6, 0.0, 0.0, np.nan, 0.0, 0.0, 0.0, 1e-6, 3e-7])
    dual = np.array([0.0, 0.0, np.nan, 0.0, 0.0, 1e-5, 0.0, 0.0, 0.0, np.nan])
    fallback = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0])
    ok = harness.step_success(
        make_trace(status=status, primal=primal, dual=dual, fallback=fallback), tol=1e-6
    )
    assert ok.dtype == bool
    # 0 ok; 1 primal over tol; 2 tracking without duals ok; 3 inaccurate; 4 primal nan;
    # 5 dual over tol; 6 fallback; 7 max_iter; 8 exactly tol ok; 9 no duals ok
    np.testing.assert_array_equal(ok, [1, 0, 1, 0, 0, 0, 0, 0, 1, 1])
    loose = harness.step_success(
        make_trace(status=status, primal=primal, dual=dual, fallback=fallback), tol=1e-3
    )
    np.testing.assert_array_equal(loose, [1, 1, 1, 0, 0, 1, 0, 0, 1, 1])


def test_shifted_geomean_hand() -> None:
    # shift 10 over the finite values 1, 10, 100: (11 * 20 * 110)^(1/3) - 10
    v = np.array([1.0, 10.0, np.nan, 100.0, np.inf])
    assert harness.shifted_geomean(v, 10.0) == pytest.approx(24200 ** (1 / 3) - 10, rel=1e-12)
    assert harness.shifted_geomean(np.array([1.0, 4.0, 16.0]), 0.0) == pytest.approx(4.0)
    assert harness.shifted_geomean(np.array([5.0, 5.0]), 10.0) == pytest.approx(5.0)
    assert math.isnan(harness.shifted_geomean(np.array([np.nan]), 10.0))
    assert math.isnan(harness.shifted_geomean(np.array([]), 10.0))


def test_a_row_within_the_active_tolerance_counts_as_active() -> None:
    """violation_and_active against numpy: x puts row 0 at G x = h - tol / 2 (active: within
    tol of its bound, though not violated); the count is every row with G x >= h - tol."""
    from conftest import random_qps

    from scara_qp.backends.kkt import violation_and_active

    tol = 1e-6
    qp = next(q for q in random_qps(cull=False, count=5) if q.m)
    g = qp.G[0]
    x = g * (qp.h[0] - tol / 2) / (g @ g)
    _, active = violation_and_active(qp, x, tol)
    assert active == int((qp.G @ x - qp.h >= -tol).sum()) >= 1

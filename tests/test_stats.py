"""Population statistics against hand computations on small tables, bootstrap intervals that
cover a known parameter on simulated data, performance profiles, Pareto fronts, and the
ranking's rules (same runs for every backend, an unsafe run is no success)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from scara_qp.simulation.metrics import SAFETY_TOL
from scara_qp.study import stats
from scara_qp.study.population import per_run, statistics, tables
from scara_qp.study.report import contestants, ranking


def test_median_and_rate_with_their_intervals() -> None:
    e = stats.median(np.array([1.0, 2.0, 3.0, 4.0, 100.0]))
    assert e.value == 3.0 and e.n == 5 and 1.0 <= e.low <= 3.0 <= e.high <= 100.0
    assert stats.median(np.array([1.0, 2.0, 3.0, 4.0, 100.0])) == e  # seeded: the same twice
    r = stats.rate(np.array([True, True, False, False]))
    assert r.value == 0.5 and 0.0 <= r.low < 0.5 < r.high <= 1.0
    assert stats.rate(np.ones(7, bool)) == stats.Estimate(1.0, 1.0, 1.0, 7)
    assert math.isnan(stats.median(np.array([np.nan])).value)
    assert stats.median(np.array([2.0, np.nan, 4.0])).value == 3.0  # nan left out


def test_rule_of_three_is_the_exact_zero_failure_bound() -> None:
    n = 100
    bound = stats.rule_of_three(n)
    assert (1 - bound) ** n == pytest.approx(0.05)  # P(no failure in n | rate = bound) = 5%
    assert 0.029 < bound < 0.031


@pytest.mark.parametrize("kind", ["median", "rate"])
def test_bootstrap_intervals_cover_the_true_parameter(kind: str) -> None:
    """300 simulated samples of 60 runs: the 95% intervals hold the true median of N(2, 1)
    (or the true rate 0.3) about 95% of the time (percentile bootstrap runs slightly short at
    n = 60: 0.88 .. 0.99 accepted, and far from the 0.5 a broken interval would give)."""
    rng = np.random.default_rng(1)
    hits = 0
    for k in range(300):
        if kind == "median":
            e, truth = stats.median(rng.normal(2.0, 1.0, 60), seed=k), 2.0
        else:
            e, truth = stats.rate(rng.uniform(size=60) < 0.3, seed=k), 0.3
        hits += e.low <= truth <= e.high
    assert 0.88 <= hits / 300 <= 0.99


def test_iqr_and_text() -> None:
    assert stats.iqr(np.array([1.0, 2.0, 3.0, 4.0, 5.0])) == (2.0, 4.0)
    assert stats.Estimate(0.5, 0.25, 0.75, 4).text(percent=True) == "50.0% [25.0, 75.0]"
    assert stats.Estimate(0.0012, 0.001, 0.002, 4).text(1e3) == "1.2 [1, 2]"
    assert stats.Estimate(math.nan, math.nan, math.nan, 0).text() == "-"


def test_performance_profile_by_hand() -> None:
    times = np.array([[1.0, 2.0], [2.0, 1.0], [1.0, np.inf], [np.inf, np.inf]])
    prof = stats.performance_profile(times, np.array([1.0, 2.0, 10.0]))
    # solver 0: ratios 1, 2, 1, inf; solver 1: 2, 1, inf, inf (of 4 problems)
    np.testing.assert_array_equal(prof, [[0.5, 0.75, 0.75], [0.25, 0.5, 0.5]])


def test_pareto_front_by_hand() -> None:
    x = np.array([1.0, 2.0, 3.0, 1.5, np.nan, 1.0])
    y = np.array([5.0, 2.0, 1.0, 4.0, 0.0, 6.0])
    # (1, 5), (2, 2), (3, 1), (1.5, 4) are not dominated; (1, 6) is by (1, 5); nan never on it
    assert stats.pareto_front(x, y).tolist() == [True, True, True, True, False, False]


def _rows() -> pd.DataFrame:
    """Two backends on four scenarios of one population (repeat 0), backend A timed on two."""
    d0 = 0.03
    base = {
        "population": "pop", "variant": "", "model": "points", "profile": "default",
        "group": "g", "n_robots": 3, "d0": d0, "error": "", "steps": 100, "success_rate": 1.0,
    }  # fmt: skip
    rows = []
    # A: guarded minima d0 + (2, 1, 0, -2) mm: the last unsafe by 2 mm; B: all safe
    for k, (ga, la, tr, fb, act) in enumerate(
        [(2e-3, -1e-3, 1e-3, 0, 10), (1e-3, 1e-3, 2e-3, 0, 20), (0.0, 0.0, 3e-3, 10, 30),
         (-2e-3, -3e-3, 4e-3, 0, 40)]
    ):  # fmt: skip
        rows.append(base | {
            "backend": "A", "scenario": f"s{k}", "repeat": 0, "timing_valid": False,
            "min_guarded_distance": d0 + ga, "min_link_clearance": d0 + la,
            "guarded_violation_depth": max(0.0, -ga), "link_violation_depth": max(0.0, -la),
            "tracking_rms": tr, "fallbacks": fb, "active_steps": act,
        })  # fmt: skip
        rows.append(base | {
            "backend": "B", "scenario": f"s{k}", "repeat": 0, "timing_valid": False,
            "min_guarded_distance": d0 + 5e-3, "min_link_clearance": d0 + 5e-3,
            "guarded_violation_depth": 0.0, "link_violation_depth": 0.0,
            "tracking_rms": 2 * tr, "fallbacks": 0, "active_steps": 50,
        })  # fmt: skip
    for k, t in enumerate([10.0, 30.0]):
        rows.append(rows[2 * k] | {
            "repeat": 1, "timing_valid": True, "solve_us_median": t, "solve_us_p99": 3 * t,
            "solve_us_max": 10 * t, "step_us_median": t + 5, "step_us_p99": 3 * t + 5,
            "step_us_max": 10 * t + 5,
        })  # fmt: skip
    return pd.DataFrame(rows)


def test_population_statistics_by_hand() -> None:
    runs = per_run(_rows())
    stat = statistics(runs).set_index("backend")
    a, b = stat.loc["A"], stat.loc["B"]
    assert a["runs"] == 4 and a["timed"] == 2 and b["timed"] == 0
    assert a["safe"] == 0.75 and b["safe"] == 1.0  # one of A's four runs is 2 mm deep
    assert a["link_safe"] == 0.5  # link minima d0 - 1 mm and d0 - 3 mm fail
    assert a["depth"] == 0.0 and a["depth_max"] == pytest.approx(2e-3)
    assert a["tracking"] == pytest.approx(2.5e-3) and b["tracking"] == pytest.approx(5e-3)
    assert (a["tracking_q1"], a["tracking_q3"]) == pytest.approx((1.75e-3, 3.25e-3))
    assert a["fallback"] == pytest.approx(0.025) and a["active"] == pytest.approx(0.25)
    assert a["solve"] == 20.0 and a["solve_p99"] == 60.0 and a["solve_max"] == 300.0
    assert a["step"] == 25.0 and a["step_max"] == 305.0
    assert b["unsafe_bound"] == pytest.approx(stats.rule_of_three(4))
    assert math.isnan(a["unsafe_bound"])
    for name in ("safe", "tracking", "solve"):
        assert a[f"{name}_low"] <= a[name] <= a[f"{name}_high"]
    text = tables(statistics(runs))[0].markdown()
    assert "| A | 4 | 75.0% [" in text and "(n = 2)" in text
    assert f"d0 - {1e3 * SAFETY_TOL:g} mm" in text


def test_a_run_that_raised_counts_as_unsafe() -> None:
    rows = _rows()
    rows.loc[0, "error"] = "RuntimeError: boom"
    stat = statistics(per_run(rows)).set_index("backend")
    assert stat.loc["A", "safe"] == 0.5 and stat.loc["A", "runs"] == 4


def _ranking_rows() -> pd.DataFrame:
    base = {
        "model": "points", "variant": "", "profile": "default", "duration": 1.0, "quick": False,
        "error": "", "primal_median": 1e-9, "dual_median": 1e-9, "solve_us_sgm": 10.0,
    }  # fmt: skip
    rows = []
    for backend, scenarios in (("daqp", "xyz"), ("osqp", "xy"), ("rnn:k0=1000.0", "x")):
        for s in scenarios:
            for rep in (0, 1):
                rows.append(base | {
                    "backend": backend, "scenario": s, "digest": s, "repeat": rep,
                    "timing_valid": rep == 1, "success_rate": 1.0,
                    "guarded_violation_depth": 0.0,
                })  # fmt: skip
    return pd.DataFrame(rows)


def test_every_ranked_backend_is_ranked_on_the_same_runs() -> None:
    rows = _ranking_rows()
    ranked, common, left = contestants(rows)
    assert ranked == ["daqp", "osqp"] and left == ["rnn:k0=1000.0"]
    assert len(common) == 2  # z only daqp ran: not counted for anyone
    table = ranking(rows, "default")
    assert "over the 2 instances" in table.caption and "rnn:k0=1000.0" in table.caption
    assert [r[0] for r in table.rows] == ["daqp", "osqp"]


def test_an_unsafe_run_is_no_success_in_the_ranking() -> None:
    rows = _ranking_rows()
    bad = (rows["backend"] == "osqp") & (rows["scenario"] == "x") & (rows["repeat"] == 0)
    rows.loc[bad, "guarded_violation_depth"] = 2 * SAFETY_TOL
    table = {r[0]: r for r in ranking(rows, "default").rows}
    assert table["daqp"][1] == "100.0%" and table["osqp"][1] == "50.0%"


def test_zero_failure_bound_counts_runs_not_timing_repeats() -> None:
    """B, safe on its 4 runs, gets 2 timing repeats of each: still 4 runs, so its bound is the
    rule of three for n = 4 (over its 12 rows it would claim a bound three times tighter)."""
    rows = _rows()
    b = rows[rows["backend"] == "B"]
    timed = [b.assign(repeat=r, timing_valid=True, solve_us_median=10.0) for r in (1, 2)]
    stat = statistics(per_run(pd.concat([rows, *timed], ignore_index=True))).set_index("backend")
    assert stat.loc["B", "runs"] == 4 and stat.loc["B", "timed"] == 8
    assert stat.loc["B", "unsafe_bound"] == pytest.approx(stats.rule_of_three(4))


def test_a_step_succeeds_only_solved_within_tolerance_and_without_fallback() -> None:
    """step_success clause by clause, one step each: said solved (or tracking), primal and dual
    residuals at most tol (no duals reported: judged without them), no fallback applied."""
    from types import SimpleNamespace

    from scara_qp.study.harness import step_success

    steps = [  # status, primal, dual, fallback, success
        ("solved", 1e-9, 1e-9, 0, True),
        ("solved", 1e-9, np.nan, 0, True),  # a backend without duals
        ("tracking", 1e-9, 1e-9, 0, True),
        ("inaccurate", 1e-9, 1e-9, 0, False),
        ("solved", 2e-6, 1e-9, 0, False),
        ("solved", np.nan, 1e-9, 0, False),
        ("solved", 1e-6, 1e-6, 0, True),  # at the tolerance
        ("solved", 1e-9, 2e-6, 0, False),
        ("solved", 1e-9, 1e-9, 1, False),  # the simulator replaced the answer
    ]
    status, primal, dual, fb, want = zip(*steps, strict=True)
    trace = SimpleNamespace(
        status=np.array(status, dtype=object), primal=np.array(primal), dual=np.array(dual),
        fallback=np.array(fb),
    )  # fmt: skip
    assert step_success(trace, 1e-6).tolist() == list(want)


def test_with_no_shared_instance_the_backend_with_fewest_is_left_out() -> None:
    """daqp ran x, y, z, osqp x, y and clarabel z only: no instance all three ran, so clarabel
    (fewest) is left out and daqp and osqp are ranked on x and y."""
    rows = _ranking_rows()
    rows = rows[rows["backend"] != "rnn:k0=1000.0"]
    extra = rows[(rows["backend"] == "daqp") & (rows["scenario"] == "z")]
    rows = pd.concat([rows, extra.assign(backend="clarabel")], ignore_index=True)
    ranked, common, left = contestants(rows)
    assert ranked == ["daqp", "osqp"] and left == ["clarabel"] and len(common) == 2


def test_a_timing_repeat_that_failed_is_not_timed() -> None:
    """A's second timing repeat raised: it has no times, so A still has 2 timed runs."""
    rows = _rows()
    failed = rows[rows["timing_valid"]].iloc[:1].assign(repeat=2, error="MemoryError: x")
    stat = statistics(per_run(pd.concat([rows, failed], ignore_index=True)))
    assert stat.set_index("backend").loc["A", "timed"] == 2

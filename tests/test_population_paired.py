"""The population report's paired statistics on small hand-made tables: the threshold rates,
crossing and fallback marks, McNemar lines for every two grid points that differ in one thing,
the equal-k0-rho comparison, the crossed capsule runs named."""

from __future__ import annotations

import pandas as pd
import pytest
from test_stats import _rows

from scara_qp.study import stats
from scara_qp.study.population import (
    crossed_lines,
    equal_k0_rho,
    paired_tests,
    per_run,
    statistics,
    tables,
    threshold_table,
)


def test_threshold_rates_by_hand() -> None:
    """A's guarded minima set to d0 + (2, 1, 0, -1.5) mm: safe at 0.1, 0.5 and 1 mm in 3 of
    4 runs, at 2 mm in all 4."""
    rows = _rows()
    deep = (rows["backend"] == "A") & (rows["scenario"] == "s3")
    rows.loc[deep, "min_guarded_distance"] = rows.loc[deep, "d0"] - 1.5e-3
    stat = statistics(per_run(rows)).set_index("backend")
    a = stat.loc["A"]
    assert [a[f"safe_{t}mm"] for t in ("0.1", "0.5", "1", "2")] == [0.75, 0.75, 0.75, 1.0]
    e = stats.clopper_pearson(3, 4)
    assert (a["safe_0.1mm_low"], a["safe_0.1mm_high"]) == pytest.approx((e.low, e.high))
    text = threshold_table(statistics(per_run(rows))).markdown()
    assert "safe at d0 - 2 mm" in text and "100.0% [39.8, 100.0]" in text


def test_fallback_and_crossings_are_marked() -> None:
    rows = _rows()
    rows["model"] = "capsules"
    rows["crossed_steps"] = 0
    rows["crossed_longest_s"] = 0.0
    first = (rows["backend"] == "A") & (rows["scenario"] == "s3")
    rows.loc[first, ["crossed_steps", "crossed_longest_s"]] = [40, 0.03]
    runs = per_run(rows)
    stat = statistics(runs).set_index("backend")
    assert stat.loc["A", "crossed"] == 0.25 and stat.loc["A", "fell_back"] == 0.25
    assert stat.loc["A", "crossed_runs"] == "s3"
    text = tables(statistics(runs))[0].markdown()
    assert "(fallback in 1)" in text and "(capped at d0: 1 crossed)" in text
    by_backend = {r[4]: r for r in threshold_table(statistics(runs)).rows}
    assert by_backend["A"][-1] == "1" and by_backend["B"][-1] == "0"
    (line,) = crossed_lines(runs)
    assert "`A` on s3" in line and "40 steps" in line and "0.03 s" in line


def test_paired_tests_compare_one_difference_at_a_time() -> None:
    """A (3 of 4 safe) against B (4 of 4): one McNemar line, B the safer, 1 vs 0 discordant,
    shared with C (B's flags: one line 'B, C'); a variant of B that is unsafe on s0 is
    compared with B (variant alone differs) but not with A (both differ); B:opt=1 (an option
    variant) is compared with B, not with A."""
    rows = _rows()
    b = rows[(rows["backend"] == "B") & (rows["repeat"] == 0)]
    extra = b.copy()
    extra["variant"] = 'safety.rows="unit"'
    extra.loc[extra["scenario"] == "s0", "min_guarded_distance"] -= 6e-3
    option = extra.copy()
    option["variant"], option["backend"] = "", "B:opt=1"
    same = b.assign(backend="C")
    tests = paired_tests(per_run(pd.concat([rows, extra, option, same], ignore_index=True)))
    pairs = {(t["backend_a"], t["variant_a"], t["backend_b"], t["variant_b"]) for _, t in
             tests.iterrows()}  # fmt: skip
    assert pairs == {
        ("B, C", "", "A", ""),
        ("B", "", "B", 'safety.rows="unit"'),
        ("B", "", "B:opt=1", ""),
    }
    ab = tests[(tests["backend_b"] == "A")].iloc[0]
    assert (ab["safe_a"], ab["safe_b"], ab["only_a"], ab["only_b"]) == (4, 3, 1, 0)
    assert ab["p"] == pytest.approx(1.0)  # one discordant scenario: p = 2 * 0.5 = 1


def test_equal_k0_rho_pairs_the_same_product() -> None:
    """rnn:k0=1e4,rho=10 against rnn (k0 = 1e5, rho = 1): k0 rho = 1e5 both; rnn:k0=1e3 has
    no partner. Approach differences b - a of +1, +2, +3, +4 mm: median 2.5 mm, largest 4."""
    base = _rows()
    base = base[(base["backend"] == "A") & (base["repeat"] == 0)]
    frames = []
    for spec, shift in (("rnn", 0.0), ("rnn:k0=10000.0,rho=10.0", None), ("rnn:k0=1000.0", 0)):
        part = base.copy()
        part["backend"] = spec
        if shift is None:
            part["min_guarded_distance"] += [1e-3, 2e-3, 3e-3, 4e-3]
        part["iterations_median"] = 100.0 if shift is not None else 500.0
        frames.append(part)
    (line,) = equal_k0_rho(per_run(pd.concat(frames, ignore_index=True))).to_dict("records")
    assert line["backend_a"] == "rnn" and line["backend_b"] == "rnn:k0=10000.0,rho=10.0"
    assert line["k0rho"] == 1e5 and line["runs"] == 4 and line["rows"] == "paper"
    assert line["margin_diff"] == pytest.approx(2.5e-3)
    assert line["margin_diff_max"] == pytest.approx(4e-3)
    assert line["margin_diff_low"] <= 2.5e-3 <= line["margin_diff_high"]
    assert (line["safe_a"], line["safe_b"]) == (3, 4)
    assert (line["substeps_a"], line["substeps_b"]) == (100.0, 500.0)

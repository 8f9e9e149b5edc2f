"""Links crossed: the per-step flag (steps.csv), the per-run count (summary.json) against a
brute-force count from trace.csv with segment-intersection code written here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from scara_qp.cli import main
from scara_qp.model import scenario

# paper-encounter with robot 2's first link swung across robot 1's second link: the run starts
# crossed (allow_unsafe_start; the points model does not see links), comes apart at step 166,
# crosses again at 416 and apart at 436 (measured; the test checks it from the trace alone).
SETS = ["safety.allow_unsafe_start=true", "duration=2.0", "robots.2.q0=[3.21, 1.1484]"]


def _ends(base, links, q1, q2) -> list[np.ndarray]:
    p1 = np.array([base[0] + links[0] * math.cos(q1), base[1] + links[0] * math.sin(q1)])
    a = q1 + q2
    return [np.asarray(base, float), p1, p1 + links[1] * np.array([math.cos(a), math.sin(a)])]


def _intersect(p, p2, r, r2) -> bool:
    """Whether segments [p, p2], [r, r2] share a point: p + s (p2 - p) = r + t (r2 - r) for
    some s, t in [0, 1] (Cramer's rule; parallel segments here never are)."""
    u, v, w = p2 - p, r2 - r, r - p
    den = u[0] * v[1] - u[1] * v[0]
    assert abs(den) > 1e-12
    s = (w[0] * v[1] - w[1] * v[0]) / den
    t = (w[0] * u[1] - w[1] * u[0]) / den
    return 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0


def test_crossed_steps_equal_a_brute_force_count(tmp_path: Path) -> None:
    sets = [a for item in SETS for a in ("--set", item)]
    rc = main(["run", "paper-encounter", "--backend", "daqp", *sets, "--out", str(tmp_path)])
    assert rc == 0
    sc = scenario.load("paper-encounter", SETS)
    trace = pd.read_csv(tmp_path / "trace.csv")
    crossed = []
    for _, step in trace.groupby("step", sort=True):
        ends = [
            _ends(sc.raw["robots"][r]["base"], sc.raw["robots"][r]["links"], q1, q2)
            for r, q1, q2 in zip(step["robot"], step["q1"], step["q2"], strict=True)
        ]
        crossed.append(
            any(
                _intersect(ends[i][a], ends[i][a + 1], ends[j][b], ends[j][b + 1])
                for i in range(len(ends))
                for j in range(i + 1, len(ends))
                for a in range(2)
                for b in range(2)
            )
        )
    crossed = np.array(crossed)
    changes = np.flatnonzero(np.diff(crossed.astype(int))) + 1
    assert crossed[0] and len(changes) >= 3  # crossed, apart, crossed again, apart
    metrics = json.loads((tmp_path / "summary.json").read_text())["metrics"]
    assert metrics["crossed_steps"] == crossed.sum()
    steps = pd.read_csv(tmp_path / "steps.csv")
    np.testing.assert_array_equal(steps["links_crossed"].to_numpy(), crossed.astype(int))
    longest = max(np.diff(np.concatenate([[0], changes, [len(crossed)]]))[0::2])
    assert math.isclose(metrics["crossed_longest_s"], longest * sc.dt)
    # the link clearance of a crossed run is 0: its depth is the cap d0, not a measurement
    assert metrics["min_link_clearance"] == 0.0
    assert metrics["link_violation_depth"] == sc.d0


def _meet(p, p2, r, r2) -> bool:
    """Whether segments [p, p2], [r, r2] (integer points) share a point, in exact rationals:
    Cramer's rule where they are not parallel; where they are, collinear and overlapping."""
    from fractions import Fraction as F

    u = (F(p2[0] - p[0]), F(p2[1] - p[1]))
    v = (F(r2[0] - r[0]), F(r2[1] - r[1]))
    w = (F(r[0] - p[0]), F(r[1] - p[1]))
    den = u[0] * v[1] - u[1] * v[0]
    if den != 0:
        s = (w[0] * v[1] - w[1] * v[0]) / den
        t = (w[0] * u[1] - w[1] * u[0]) / den
        return 0 <= s <= 1 and 0 <= t <= 1
    if w[0] * u[1] - w[1] * u[0] != 0:  # parallel on two lines
        return False
    axis = 0 if u[0] != 0 or v[0] != 0 else 1
    lo, hi = sorted((p[axis], p2[axis])), sorted((r[axis], r2[axis]))
    return lo[0] <= hi[1] and hi[0] <= lo[1]


def test_the_compiled_crossing_test_equals_exact_rationals() -> None:
    """clearance._crossed on integer link ends (exact in floats) against _meet: crossing,
    touching at an end or a side, collinear overlapping, collinear apart, parallel apart (links
    of nonzero length, as every arm's)."""
    from scara_qp.model.clearance import _crossed

    rng = np.random.default_rng(5)
    ends = rng.integers(-3, 4, size=(6000, 3, 3, 2)).astype(float)  # many degenerate cases
    ends = ends[(np.diff(ends, axis=2) != 0).any(axis=3).all(axis=(1, 2))]  # links have length
    pairs = np.array([[0, 1], [0, 2], [1, 2]])
    got = np.zeros(len(ends), dtype=bool)
    _crossed(ends, pairs, got)
    links = [(i, j, a, b) for i, j in pairs for a in (0, 1) for b in (0, 1)]
    want = [
        any(_meet(e[i, a], e[i, a + 1], e[j, b], e[j, b + 1]) for i, j, a, b in links)
        for e in ends.astype(int)
    ]
    np.testing.assert_array_equal(got, want)
    assert 0.2 < got.mean() < 0.95

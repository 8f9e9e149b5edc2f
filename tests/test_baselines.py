"""The naive baseline of the speed benchmarks computes what the package computes (a fair one)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.baselines import loop_build, naive_run, naive_solve
from scara_qp import scenario
from scara_qp.backends import make_backend
from scara_qp.problem import Builder
from scara_qp.simulate import simulate

SPECS = ["paper-encounter", "line-4"]


def states(sc, count: int, seed: int, safe: bool = False):
    """Random (q, t) near q0; safe: only those where every row has h >= 0 (x = 0 feasible)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = sc.q0 + rng.uniform(-0.6, 0.6, sc.q0.shape)
        t = float(rng.uniform(0, sc.duration))
        if not safe or loop_build(sc, q, t).h.min() >= 0:
            out.append((q, t))
    return out


def rows_by_key(G, h, keys):
    return {key: (G[r], h[r]) for r, key in enumerate(keys)}


@pytest.mark.parametrize("spec", SPECS)
def test_loop_builder_matches_builder(spec):
    sc = scenario.load(spec, ["safety.cull=false"], model="points")
    builder = Builder(sc)
    for q, t in states(sc, 10, seed=1):
        ref, mine = builder.build(q, t), loop_build(sc, q, t)
        np.testing.assert_allclose(mine.H, ref.H, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(mine.f, ref.f, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(mine.lb, ref.lb)
        np.testing.assert_array_equal(mine.ub, ref.ub)
        ref_keys = list(zip(ref.robot_i, ref.robot_j, ref.feature_i, ref.feature_j, strict=True))
        expected = rows_by_key(ref.G, ref.h, [tuple(int(v) for v in k) for k in ref_keys])
        got = rows_by_key(mine.G, mine.h, mine.keys)
        assert len(got) == len(mine.keys) == mine.G.shape[0]  # no duplicate rows
        assert got.keys() == expected.keys()
        for key, (row, h) in expected.items():
            np.testing.assert_allclose(got[key][0], row, rtol=1e-12, atol=1e-14, err_msg=key)
            np.testing.assert_allclose(got[key][1], h, rtol=1e-12, atol=1e-14, err_msg=key)


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("cull", [False, True])
def test_naive_step_matches_daqp(spec, cull):
    """Same x as the package's daqp backend on the same state (culled rows never bind)."""
    sc = scenario.load(spec, [f"safety.cull={str(cull).lower()}"], model="points")
    builder = Builder(sc)
    binding = 0
    for q, t in states(sc, 10, seed=2, safe=True):
        backend = make_backend("daqp")  # a fresh one: no warm start from an unrelated state
        sol = backend.solve(builder.build(q, t))
        qp = loop_build(sc, q, t)
        x = naive_solve(qp)
        np.testing.assert_allclose(x, sol.x, atol=1e-7)
        binding += int((qp.G @ x - qp.h >= -1e-7).any())
    assert binding > 0  # some states have an active barrier: the comparison is not only tracking


def test_naive_closed_loop_matches_simulate():
    """grid-4's first 0.2 s: a barrier row binds on every step (line-4's rows stay inactive)."""
    sc = scenario.load("grid-4", ["duration=0.2"])
    ref = simulate(sc, make_backend("daqp"))
    assert (ref.active > 0).all()
    mine = naive_run(sc)
    assert mine.step_ns.shape == ref.step_ns.shape
    np.testing.assert_allclose(mine.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(mine.dq, ref.dq, atol=1e-7)
    np.testing.assert_allclose(mine.ee, ref.ee, atol=1e-9)

"""The naive baseline of the speed benchmarks computes what the package computes (a fair one)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import seg_params

from bench.baselines import LinkPairBuilder, loop_build, naive_run, naive_solve
from scara_qp import Builder, simulate
from scara_qp.backends import make_backend
from scara_qp.model import scenario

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


def test_link_pair_builder_is_the_earlier_capsule_rows():
    """LinkPairBuilder's rows (the capsule speed baseline) are one row per link pair at the
    pair's closest points (the test's own segment routine), parameters held fixed: h = k1 (|d|^2
    - D^2) / 2, a_i = -d^T J_ci, a_j = d^T J_cj; with culling, a subset of them."""
    sc = scenario.load("paper-encounter", ["safety.cull=false", "safety.link_radius=0.01"],
                       model="capsules")  # fmt: skip
    full, cut = LinkPairBuilder(sc), LinkPairBuilder(dataclasses.replace(sc, cull=True))
    D = sc.d0 + 0.02
    for q, t in states(sc, 10, seed=3):
        qp = full.build(q, t)
        assert qp.m == 4 * 3 == qp.n_candidates
        pose = sc.arms.forward(q)
        for r in range(qp.m):
            i, j, a, b = (int(v) for v in qp.index[:4, r])
            P, Q, JP, JQ = pose.points[i], pose.points[j], pose.jac[i], pose.jac[j]
            s, u = seg_params(P[a], P[a + 1], Q[b], Q[b + 1])
            d = (1 - s) * P[a] + s * P[a + 1] - (1 - u) * Q[b] - u * Q[b + 1]
            np.testing.assert_allclose(qp.h[r], 0.5 * sc.gain * (d @ d - D**2), atol=1e-13)
            np.testing.assert_allclose(
                qp.a_i[r], -d @ ((1 - s) * JP[a] + s * JP[a + 1]), atol=1e-13
            )
            np.testing.assert_allclose(qp.a_j[r], d @ ((1 - u) * JQ[b] + u * JQ[b + 1]), atol=1e-13)
        culled = cut.build(q, t)
        np.testing.assert_array_equal(culled.G, qp.G[culled.row_id])
    with pytest.raises(ValueError, match="capsules"):
        LinkPairBuilder(scenario.load("paper-encounter"))


def test_capsules_target_and_its_report():
    """bench.capsules runs both capsule row forms through the same closed loop (a short one
    here) and speed.md's section states the ratio it checks."""
    from bench.capsules import capsules_study
    from bench.report import capsules_report

    res = capsules_study(rounds=1, steps=60, warmup=10)
    assert res["candidates"] == {"point_to_link": 12 * 1208, "link_pairs": 4 * 1208}
    for key in ("point_to_link", "link_pairs"):
        assert res[key]["rows_mean"] > 0 and res[key]["step_us"] > 0
    assert res["ratio_step"] == res["point_to_link"]["step_us"] / res["link_pairs"]["step_us"]
    checks = {}
    text = "\n".join(capsules_report(res, checks))
    ((name, ok),) = checks.items()
    assert ok == (res["ratio_step"] <= 2.0) and name.startswith("5. capsules step at grid-64")
    assert f"**{res['ratio_step']:.2f}x**" in text


def test_loop_study_and_its_report(monkeypatch: pytest.MonkeyPatch):
    """bench.loop measures the compiled loop against the Python loop and groups against one QP
    (short runs here); speed.md's section 6 states each budget with its measurement, met or
    missed (with why), never PASS or FAIL."""
    import bench.loop as loop
    from bench.report import loop_report

    monkeypatch.setattr(loop, "LOOP_CASES", {3: ("paper-encounter", 120), 64: ("grid-64", 80)})
    monkeypatch.setattr(loop, "GROUP_SIZES", (16, 64, 128))
    monkeypatch.setattr(loop, "GROUP_STEPS", 80)
    monkeypatch.setattr(loop, "WARMUP", 10)
    res = loop.loop_study(rounds=1)
    for n in (3, 64):
        c = res["compiled_vs_python"][n]
        assert c["compiled"]["loop"] == "compiled" and c["python"]["loop"] == "python"
        assert c["same_trace"] and c["max_abs_dq_diff"] == 0.0
        assert c["speedup"] == c["python"]["step_us"] / c["compiled"]["step_us"]
    assert set(res["grouped_vs_whole"]) == {64, 128}
    assert res["grouped_vs_whole"][128]["max_abs_dq_diff"] < 1e-9  # the same loop, to rounding
    checks: dict = {}
    text = "\n".join(loop_report(res, checks))
    assert len(checks) == 4 and "PASS" not in text and "FAIL" not in text
    for b in res["budgets"]:
        assert f"{b['measured']:.2f}x | {'met' if b['met'] else 'missed'}" in text

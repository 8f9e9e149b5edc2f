"""Shared fixtures: random closed-loop-like states and the QPs the builder makes of them."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from scara_qp import QP, Builder
from scara_qp.model import scenario


def random_qps(
    spec: str = "paper-encounter",
    model: str = "points",
    count: int = 20,
    seed: int = 0,
    cull: bool = False,
    spread: float = 0.6,
) -> list[QP]:
    """QPs of `spec` at random joint angles near q0 (within `spread` rad) and random times,
    keeping only states whose guarded distances are all >= d0 (so x = 0 is feasible)."""
    sc = scenario.load(spec, [f"safety.cull={str(cull).lower()}"], model=model)
    builder = Builder(sc)
    rng = np.random.default_rng(seed)
    out: list[QP] = []
    while len(out) < count:
        q = sc.q0 + rng.uniform(-spread, spread, sc.q0.shape)
        qp = builder.build(q, float(rng.uniform(0, sc.duration)))
        if qp.m == 0 or qp.h.min() >= 0:
            out.append(qp)
    return out


def contact_qps(model: str, count: int = 12, seed: int = 0, cull: bool = False) -> list[QP]:
    """Builder QPs near contact: barrier gain 1.0 (instead of 10) and states within 1 rad of q0,
    kept only where every guarded distance is >= d0 (x = 0 feasible)."""
    sc = scenario.load(
        "paper-encounter", [f"safety.cull={str(cull).lower()}", "safety.gain=1.0"], model=model
    )
    builder, rng, out = Builder(sc), np.random.default_rng(seed), []
    while len(out) < count:
        qp = builder.build(sc.q0 + rng.uniform(-1.0, 1.0, sc.q0.shape), rng.uniform(0, sc.duration))
        if qp.m == 0 or qp.h.min() >= 0:
            out.append(qp)
    return out


def seg_params(p0, p1, q0, q1) -> tuple[float, float]:
    """Parameters (s, t) of the closest points of 2-D segments [p0, p1], [q0, q1] (generic
    position): the crossing if they cross, else the best endpoint-to-segment projection."""
    d1, d2, r = p1 - p0, q1 - q0, q0 - p0
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) > 1e-15:
        s = (r[0] * d2[1] - r[1] * d2[0]) / den
        t = (r[0] * d1[1] - r[1] * d1[0]) / den
        if 0 <= s <= 1 and 0 <= t <= 1:
            return s, t
    best = (math.inf, 0.0, 0.0)
    for s in (0.0, 1.0):
        x = p0 + s * d1
        t = min(1.0, max(0.0, float((x - q0) @ d2) / float(d2 @ d2)))
        best = min(best, (float(np.linalg.norm(x - q0 - t * d2)), s, t))
    for t in (0.0, 1.0):
        y = q0 + t * d2
        s = min(1.0, max(0.0, float((y - p0) @ d1) / float(d1 @ d1)))
        best = min(best, (float(np.linalg.norm(p0 + s * d1 - y)), s, t))
    return best[1], best[2]


@pytest.fixture(params=["points", "closest", "capsules"])
def model(request: pytest.FixtureRequest) -> str:
    return request.param


def population_runs(backends: list[str], count: int = 12) -> pd.DataFrame:
    """sweep rows of a population of count scenarios run by every backend (repeat 0) and timed
    (repeat 1), with metrics drawn at random (seeded); rnn specs unsafe on some runs."""
    rng = np.random.default_rng(1)
    rows = []
    for b, repeat, k in itertools.product(backends, (0, 1), range(count)):
        unsafe = b.startswith("rnn") and ":" in b and rng.random() < 0.4
        rows.append(
            {
                "group": "population", "population": "random-2-8", "scenario": f"random-{k}",
                "variant": "", "model": "points", "backend": b, "profile": "default",
                "repeat": repeat, "timing_valid": repeat == 1, "n_robots": 3, "d0": 0.05,
                "min_guarded_distance": 0.05 - (2e-3 if unsafe else -rng.uniform(0, 0.02)),
                "min_link_clearance": 0.05 + rng.uniform(-0.01, 0.02),
                "guarded_violation_depth": 2e-3 if unsafe else 0.0,
                "link_violation_depth": 0.0, "tracking_rms": rng.uniform(5e-3, 9e-3),
                "solve_us_median": rng.uniform(5, 500), "solve_us_p99": 900.0,
                "solve_us_max": 1000.0, "step_us_median": rng.uniform(20, 600),
                "step_us_p99": 900.0, "step_us_max": 1200.0, "fallbacks": 0, "steps": 1000,
                "active_steps": 300, "success_rate": 1.0, "error": "",
            }
        )  # fmt: skip
    return pd.DataFrame(rows)

"""Shared fixtures: random closed-loop-like states and the QPs the builder makes of them."""

from __future__ import annotations

import numpy as np
import pytest

from scara_qp import scenario
from scara_qp.problem import QP, Builder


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


@pytest.fixture(params=["points", "closest", "capsules"])
def model(request: pytest.FixtureRequest) -> str:
    return request.param

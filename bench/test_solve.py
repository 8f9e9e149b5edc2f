"""Per-backend solve time on a recorded closed-loop QP sequence: one round replays the window
in order through one fresh backend instance (its setup and warm starts included), on fresh
copies of the QPs (no dense H, G cached by an earlier solve)."""

from __future__ import annotations

import pytest

from bench.common import replay_specs
from bench.conftest import SIZES
from scara_qp.backends import make_backend

ROUNDS = {"N=3": 10, "N=32": 5}


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("spec", replay_specs())
def test_solve_sequence(benchmark, windows, spec, size):
    w = windows[size]
    benchmark.group = f"solve {size}: {len(w.qps)} recorded QPs per round"
    benchmark.extra_info.update(items=len(w.qps), backend=spec, sequence=w.trace.scenario.name)

    def setup():
        backend = make_backend(spec)
        backend.start(w.dt)
        return (backend, w.fresh_qps()), {}

    def run(backend, qps):
        return [backend.solve(qp) for qp in qps]

    sols = benchmark.pedantic(run, setup=setup, rounds=ROUNDS[size], warmup_rounds=1)
    assert len(sols) == len(w.qps)

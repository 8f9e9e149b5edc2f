"""The rnn (tracking mode, k0 = 1e5): compiled kernel against the numpy substep loop, replaying
the same recorded N = 3 window (steps 1800-2100 of paper-encounter, the barrier binding)."""

from __future__ import annotations

import pytest

from scara_qp.backends import make_backend

SPECS = {"rnn": 10, "rnn:compiled=false": 3}  # spec: rounds


@pytest.mark.parametrize("spec", SPECS)
def test_rnn_sequence(benchmark, windows, spec):
    w = windows["N=3"]
    qps = w.trace.qps[1800:2100]
    benchmark.group = f"rnn N=3: {len(qps)} recorded QPs per round"
    benchmark.extra_info.update(items=len(qps), backend=spec)

    def setup():
        backend = make_backend(spec)
        backend.start(w.dt)
        return (backend, w.fresh_qps(qps)), {}

    def run(backend, qps):
        return [backend.solve(qp) for qp in qps]

    benchmark.pedantic(run, setup=setup, rounds=SPECS[spec], warmup_rounds=1)

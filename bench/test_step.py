"""Whole closed-loop steps at N = 3 (paper-encounter): the package (daqp) against the naive
path of bench.baselines. One round is STEPS steps from q0 (the barrier rows appear at ~900)."""

from __future__ import annotations

import numpy as np

from bench.baselines import naive_run
from bench.common import SMALL, load
from scara_qp import simulate
from scara_qp.backends import make_backend

STEPS = 2000
GROUP = f"step N=3: {STEPS} closed-loop steps per round"


def test_step_simulate(benchmark):
    """scara_qp.simulate with daqp: its whole call, bookkeeping off the timed path included.
    extra_info timed_step_us_median: the median of simulate's own step_ns (the timed span:
    build, solve, apply, Euler, distances) in the last round."""
    sc = load(*SMALL)
    benchmark.group = GROUP
    trace = benchmark.pedantic(
        lambda: simulate(sc, make_backend("daqp"), steps=STEPS), rounds=3, warmup_rounds=1
    )
    assert trace.n_steps == STEPS
    timed = float(np.median(trace.step_ns)) / 1e3
    benchmark.extra_info.update(items=STEPS, timed_step_us_median=timed)


def test_step_naive(benchmark):
    """Loop builder + fresh dense qpsolvers.solve_qp(daqp) + Euler + record."""
    sc = load(*SMALL)
    benchmark.group = GROUP
    benchmark.extra_info.update(items=STEPS)
    trace = benchmark.pedantic(lambda: naive_run(sc, steps=STEPS), rounds=3, warmup_rounds=1)
    assert trace.q.shape[0] == STEPS

"""Whole closed-loop steps at N = 3 (paper-encounter): the package (daqp) against the naive
path of bench.baselines. One round is STEPS steps from q0 (the barrier rows appear at ~900)."""

from __future__ import annotations

import time

import numpy as np

from bench.baselines import naive_run
from bench.common import SMALL, load
from scara_qp.backends import make_backend, timed_solve
from scara_qp.clearance import metric_pairs, min_distances
from scara_qp.problem import Builder
from scara_qp.simulate import simulate

STEPS = 2000
GROUP = f"step N=3: {STEPS} closed-loop steps per round"


def test_step_simulate(benchmark):
    """scara_qp.simulate with daqp: its whole call, bookkeeping off the timed path included."""
    sc = load(*SMALL)
    benchmark.group = GROUP
    benchmark.extra_info.update(items=STEPS)
    trace = benchmark.pedantic(
        lambda: simulate(sc, make_backend("daqp"), steps=STEPS), rounds=3, warmup_rounds=1
    )
    assert trace.n_steps == STEPS


def test_step_timed_path(benchmark):
    """What simulate times per step, without its bookkeeping: assemble, solve, clip, Euler,
    distances, logging of q, x and the end effectors."""
    sc = load(*SMALL)
    N = sc.n_robots
    benchmark.group = GROUP
    benchmark.extra_info.update(items=STEPS)

    def run():
        builder, backend, pairs = Builder(sc), make_backend("daqp"), metric_pairs(sc.arms)
        backend.start(sc.dt)
        q = sc.q0.copy()
        q_log, x_log, ee_log = (
            np.zeros((STEPS, N, 2)),
            np.zeros((STEPS, 2 * N)),
            np.zeros((STEPS, N, 2)),
        )
        clock = time.perf_counter_ns
        for k in range(STEPS):
            clock()
            qp, pose = builder.assemble(q, k * sc.dt)
            sol, _ = timed_solve(backend, qp)
            x = np.clip(sol.x, qp.lb, qp.ub)
            q_log[k], x_log[k], ee_log[k] = q, x, pose.end_effector
            q = q + sc.dt * x.reshape(N, 2)
            min_distances(pose, pairs, sc.link_radius)
            clock()
        return q_log

    benchmark.pedantic(run, rounds=3, warmup_rounds=1)


def test_step_naive(benchmark):
    """Loop builder + fresh dense qpsolvers.solve_qp(daqp) + Euler + record."""
    sc = load(*SMALL)
    benchmark.group = GROUP
    benchmark.extra_info.update(items=STEPS)
    trace = benchmark.pedantic(lambda: naive_run(sc, steps=STEPS), rounds=3, warmup_rounds=1)
    assert trace.q.shape[0] == STEPS

"""Builder time against the loop builder of bench.baselines on recorded closed-loop states."""

from __future__ import annotations

import pytest

from bench.baselines import loop_build
from bench.conftest import SIZES
from scara_qp import Builder

LOOP_STATES = {"N=3": 1000, "N=32": 5}  # the loop builder takes ~20 ms a call at N = 32


@pytest.mark.parametrize("size", SIZES)
def test_builder(benchmark, windows, size):
    w = windows[size]
    builder = Builder(w.trace.scenario)
    benchmark.group = f"build {size} (per round; per state: items)"
    benchmark.extra_info.update(items=len(w.states), cull=w.trace.scenario.cull)

    def run():
        for q, t in w.states:
            builder.assemble(q, t)

    benchmark.pedantic(run, rounds=10, warmup_rounds=1)


@pytest.mark.parametrize("size", SIZES)
def test_loop_builder(benchmark, windows, size):
    w = windows[size]
    sc = w.trace.scenario
    states = w.states[: LOOP_STATES[size]]
    benchmark.group = f"build {size} (per round; per state: items)"
    benchmark.extra_info.update(items=len(states), cull=False)

    def run():
        for q, t in states:
            loop_build(sc, q, t)

    benchmark.pedantic(run, rounds=3, warmup_rounds=1)

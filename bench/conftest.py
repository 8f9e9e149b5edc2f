"""Fixtures of the pytest-benchmark suite: the recorded closed-loop QP sequences and states.

Each sequence is recorded once per session (bench.common.record, daqp's closed loop) and a
window of it is replayed by the benchmarks: N = 3 steps 1500-2500 of paper-encounter (rows
present, the barrier binding from step ~1900), N = 32 the first 100 steps of grid-32 (cull on).
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from bench.common import LARGE, SMALL, fresh, record
from scara_qp import QP, Trace

WINDOWS = {"N=3": (SMALL, slice(1500, 2500)), "N=32": (LARGE, slice(0, 100))}
SIZES = tuple(WINDOWS)


@dataclass(frozen=True)
class Window:
    """A window of a recorded run: its QPs and the states (q, t) they were built at."""

    label: str
    trace: Trace
    qps: list[QP]
    states: list[tuple]

    @property
    def dt(self) -> float:
        return self.trace.scenario.dt

    def fresh_qps(self, qps: list[QP] | None = None) -> list[QP]:
        """Copies of the window's QPs (or of `qps`) without cached dense matrices."""
        return [fresh(qp) for qp in (self.qps if qps is None else qps)]


@pytest.fixture(scope="session")
def windows() -> dict[str, Window]:
    out = {}
    for label, ((name, overrides), window) in WINDOWS.items():
        tr = record(name, overrides)
        steps = range(tr.n_steps)[window]
        states = [(tr.q[k], float(tr.t[k])) for k in steps]
        out[label] = Window(label, tr, tr.qps[window], states)
    return out

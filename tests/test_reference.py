"""The optimality error is never measured against the solver under test: the reference solve
skips the package that solves for the backend (DAQP's answers against quadprog's, ...)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from conftest import contact_qps

import scara_qp.backends.reference as reference
from scara_qp import load
from scara_qp.backends import make_backend

sim = importlib.import_module(
    "scara_qp.simulation.simulate"
)  # the module; scara_qp.simulation.simulate is the function


@pytest.mark.parametrize(
    "spec, package",
    [("daqp", "daqp"), ("qpsolvers-naive", "daqp"), ("qpsolvers:daqp", "daqp"),
     ("quadprog", "quadprog"), ("clarabel", "clarabel"), ("rnn", None)],
)  # fmt: skip
def test_each_backend_names_the_package_that_solves_it(spec: str, package) -> None:
    assert make_backend(spec).solver_package == package


def test_the_avoided_reference_is_never_called_and_the_others_agree(monkeypatch) -> None:
    calls: list[str] = []
    for name, fn in list(reference.REFERENCES.items()):

        def spy(qp, fn=fn, name=name):
            calls.append(name)
            return fn(qp)

        monkeypatch.setitem(reference.REFERENCES, name, spy)
    for qp in contact_qps("points", count=6, seed=5):
        for avoid in ("daqp", "quadprog", "clarabel"):
            calls.clear()
            sol = reference.reference_solve(qp, avoid)
            assert avoid not in calls and sol.status == "solved"
            np.testing.assert_allclose(sol.x, reference.reference_solve(qp).x, atol=1e-7)


def test_daqps_optimality_error_comes_from_another_solver(monkeypatch) -> None:
    used: list[str | None] = []
    real = reference.reference_solve

    def record(qp, avoid=None):
        used.append(avoid)
        return real(qp, avoid)

    monkeypatch.setattr(sim, "reference_solve", record)
    trace = sim.simulate(
        load("paper-encounter", ["duration=0.05"]), make_backend("daqp"), reference=True
    )
    assert set(used) == {"daqp"} and np.isfinite(trace.opt_error).all()
    assert trace.opt_error.max() < 1e-8  # DAQP against quadprog: two exact solvers agree

"""The traces bench keeps for the figures (runs/*.npz): what a reloaded trace draws matches the
simulated one to better than the figures show, and the default sweep's traces fit their size
budget."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scara_qp import ScaraQPError, Trace, simulate
from scara_qp.backends import make_backend
from scara_qp.model import scenario
from scara_qp.simulation.outputs import load_trace, save_trace, trace_bound
from scara_qp.study.plots import ERROR_FLOOR
from scara_qp.study.publish import TRACE_BUDGET_MB
from scara_qp.study.sweep import read_sweep


@pytest.fixture(scope="module")
def trace() -> Trace:
    """0.5 s of the paper's encounter (500 steps) with DAQP, capsules (link radius > 0)."""
    sc = scenario.load("paper-encounter", ["duration=0.5"], model="capsules")
    return simulate(sc, make_backend("daqp"))


def test_reloaded_trace_draws_the_same(trace: Trace, tmp_path: Path) -> None:
    path = tmp_path / "run.npz"
    save_trace(trace, path)
    back = load_trace(path)
    assert back.backend == trace.backend and back.scenario.to_toml() == trace.scenario.to_toml()
    np.testing.assert_array_equal(back.t, trace.t)  # recomputed exactly: k dt
    np.testing.assert_array_equal(back.ref, trace.ref)  # r_d(t) from the scenario, exactly
    # float32 joint angles: end effectors, and so tracking errors, within 2e-7 m, which is 5x
    # under the floor the error panels draw from
    assert np.abs(back.ee - trace.ee).max() < 2e-7 < ERROR_FLOOR / 5 + 1e-12
    assert np.abs(back.tracking_error - trace.tracking_error).max() < 2e-7
    for key in ("min_point_distance", "min_link_clearance", "max_multiplier"):
        np.testing.assert_allclose(getattr(back, key), getattr(trace, key), rtol=1e-6, atol=1e-9)
    assert path.stat().st_size <= trace_bound(trace.scenario.n_robots, trace.n_steps)


def test_timing_trace_keeps_the_solve_times(trace: Trace, tmp_path: Path) -> None:
    path = tmp_path / "timing.npz"
    save_trace(trace, path, timing=True)
    back = load_trace(path)
    # float32 [us]: 1 ns where a solve takes under 16 ms, 1e-7 of it beyond (a JIT compile)
    np.testing.assert_allclose(back.solve_ns, trace.solve_ns, rtol=1e-7, atol=1)
    assert np.isnan(back.min_point_distance).all() and np.isnan(back.q).all()
    assert path.stat().st_size <= trace_bound(trace.scenario.n_robots, trace.n_steps, True)


def test_a_foreign_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "other.npz"
    np.savez(path, t=np.zeros(3))
    with pytest.raises(ScaraQPError, match="not a trace save_trace wrote"):
        load_trace(path)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ScaraQPError, match="not a trace"):
        load_trace(tmp_path / "junk.npz")


def test_default_sweep_traces_fit_the_budget() -> None:
    """make bench keeps the traces of the runs the figures draw: their size bound, summed over
    the packaged default sweep, is under TRACE_BUDGET_MB (the committed results/runs/)."""
    sweep = read_sweep(None)
    robots: dict[str, int] = {}
    total = 0
    for task in sweep.tasks:
        if not task.drawn:
            continue
        if task.scenario not in robots:
            robots[task.scenario] = scenario.load(task.scenario).n_robots
        total += trace_bound(robots[task.scenario], task.steps, timing=not task.accuracy)
    assert 5e6 < total <= TRACE_BUDGET_MB * 1e6

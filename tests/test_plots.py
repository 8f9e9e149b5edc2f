"""Figures and the animation: every function writes a valid image from a short real run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from scara_qp import scenario
from scara_qp.animate import animate_run
from scara_qp.backends import make_backend
from scara_qp.errors import ScaraQPError
from scara_qp.outputs import write_run
from scara_qp.plots import (
    compare_panels,
    k0_comparison,
    paper_panels,
    runtime_distribution,
    scaling,
)
from scara_qp.simulate import Trace, simulate


@pytest.fixture(scope="module")
def trace() -> Trace:
    """0.3 s (300 steps) of the paper's encounter scenario with the converged RNN."""
    sc = scenario.load("paper-encounter", ["duration=0.3"])
    return simulate(sc, make_backend("rnn-converged"))


def _image(path: Path, fmt: str) -> Image.Image:
    assert path.is_file() and path.stat().st_size > 0
    image = Image.open(path)
    assert image.format == fmt and image.size[0] > 0 and image.size[1] > 0
    return image


def test_paper_panels(trace: Trace, tmp_path: Path) -> None:
    out = paper_panels(trace, tmp_path / "sub" / "paper.png")
    assert out == tmp_path / "sub" / "paper.png"
    _image(out, "PNG")


def test_panels_without_multipliers(trace: Trace, tmp_path: Path) -> None:
    silent = dataclasses.replace(trace, max_multiplier=np.full(trace.n_steps, np.nan))
    _image(paper_panels(silent, tmp_path / "paper.png"), "PNG")
    both = {"rnn-converged": trace, "no duals": silent}
    _image(compare_panels(both, tmp_path / "compare.png"), "PNG")


def test_k0_comparison(trace: Trace, tmp_path: Path) -> None:
    slower = dataclasses.replace(trace, max_multiplier=0.5 * trace.max_multiplier)
    _image(k0_comparison({"k0=1e3": slower, "k0=1e5": trace}, tmp_path / "k0.png"), "PNG")


def test_runtime_distribution(trace: Trace, tmp_path: Path) -> None:
    times = {
        "rnn-converged": trace.solve_ns / 1e3,
        "other": np.array([5.0, 7.0, np.nan, 0.0, 9.0]),
        "empty": np.array([np.nan]),
    }
    _image(runtime_distribution(times, tmp_path / "rt.png", "solve time"), "PNG")
    with pytest.raises(ValueError, match="no backend"):
        runtime_distribution({"empty": np.array([np.nan])}, tmp_path / "none.png", "none")


def test_scaling(tmp_path: Path) -> None:
    n = np.array([2, 4, 8, 16])
    table = pd.DataFrame(
        {
            "backend": ["daqp"] * 4 + ["osqp"] * 4,
            "n_robots": np.tile(n, 2),
            "step_us_median": np.concatenate([10.0 * n, 50.0 * n]),
            "step_us_p95": np.concatenate([15.0 * n, 80.0 * n]),
        }
    )
    _image(scaling(table, tmp_path / "scaling.png"), "PNG")
    with pytest.raises(ValueError, match="step_us_p95"):
        scaling(table.drop(columns="step_us_p95"), tmp_path / "bad.png")


def test_animate_run(trace: Trace, tmp_path: Path) -> None:
    write_run(trace, tmp_path / "run")
    out = animate_run(tmp_path / "run", tmp_path / "run.gif", fps=10, max_frames=6)
    gif = _image(out, "GIF")
    assert gif.n_frames == 6


def test_animate_missing_run(tmp_path: Path) -> None:
    with pytest.raises(ScaraQPError, match="no such run folder"):
        animate_run(tmp_path / "nowhere", tmp_path / "a.gif")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ScaraQPError, match="summary.json"):
        animate_run(tmp_path / "empty", tmp_path / "a.gif")


def test_animate_malformed_run(trace: Trace, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run(trace, run)
    (run / "trace.csv").unlink()
    with pytest.raises(ScaraQPError, match="trace.csv"):
        animate_run(run, tmp_path / "a.gif")
    (run / "trace.csv").write_text("step,t,robot\n0,0.0,0\n")
    with pytest.raises(ScaraQPError, match="column missing"):
        animate_run(run, tmp_path / "a.gif")
    (run / "trace.csv").write_text("step,t,robot,q1,q2,x,y,x_ref,y_ref\n0,0,0,0,0,0,0,0,0\n")
    with pytest.raises(ScaraQPError, match="one row per step"):
        animate_run(run, tmp_path / "a.gif")
    (run / "summary.json").write_text("{not json")
    with pytest.raises(ScaraQPError, match="not valid JSON"):
        animate_run(run, tmp_path / "a.gif")
    (run / "summary.json").write_text(json.dumps({"backend": "x"}))
    with pytest.raises(ScaraQPError, match="no scenario table"):
        animate_run(run, tmp_path / "a.gif")

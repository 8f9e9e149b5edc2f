"""Figures and the animation: every function writes a valid image from a short real run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure
from PIL import Image

from scara_qp import ScaraQPError, Trace, simulate
from scara_qp.backends import REGISTRY, make_backend
from scara_qp.model import scenario
from scara_qp.simulation.outputs import write_run
from scara_qp.study.animate import _discs, animate_run
from scara_qp.study.plots import (
    FORMATS,
    backend_color,
    compare_panels,
    k0_comparison,
    paper_panels,
    runtime_distribution,
    save,
    scaling,
)
from scara_qp.study.sweep import read_sweep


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


def _saved(fig: Figure, path: Path) -> None:
    """fig is a Figure and saves as PNG, PDF and SVG."""
    assert isinstance(fig, Figure)
    png, pdf, svg = save(fig, path, ("png", "pdf", "svg"))
    _image(png, "PNG")
    assert pdf.read_bytes().startswith(b"%PDF") and b"<svg" in svg.read_bytes()[:2000]


def _line_colors(fig: Figure) -> dict[str, str]:
    return {
        line.get_label(): to_hex(line.get_color())
        for ax in fig.axes
        for line in ax.get_lines()
        if not line.get_label().startswith("_")
    }


def test_save_formats(trace: Trace, tmp_path: Path) -> None:
    fig = paper_panels(trace)
    written = save(fig, tmp_path / "sub" / "rnn_k0=1000.0")
    assert [p.name for p in written] == ["rnn_k0=1000.0.png", "rnn_k0=1000.0.pdf"]
    assert save(fig, tmp_path / "a.png", ["svg"]) == [tmp_path / "a.svg"]
    with pytest.raises(ValueError, match="png, pdf, svg"):
        save(fig, tmp_path / "b", ["jpg"])


def test_saving_twice_gives_the_same_bytes(
    trace: Trace, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No creation date in any format: scara-qp report rebuilds figures byte for byte. The two
    saves are made at different times (matplotlib dates a file by SOURCE_DATE_EPOCH if set)."""
    fig = paper_panels(trace)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1000000000")
    first = save(fig, tmp_path / "a" / "f", FORMATS)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "2000000000")
    second = save(fig, tmp_path / "b" / "f", FORMATS)
    assert [p.read_bytes() for p in first] == [p.read_bytes() for p in second]


def test_backend_colors_are_fixed_and_distinct() -> None:
    """Every registry backend, every spec of the default sweep, the scaling study's variants and
    an rnn grid of k0 (x rho, where rnn has it) has its own colour (no two closer than 0.1 in
    RGB), a function of the spec alone; specs of the same backend (k0=1e3 and k0=1000.0, rnn at
    its default k0) share it."""
    specs = set(REGISTRY) | {t.backend for t in read_sweep(None).tasks}
    specs |= {"qpsolvers:daqp", "qpsolvers:osqp", "osqp:eps=1e-9", "osqp:eps=1e-3", "mystery"}
    specs |= {"daqp:structured=false", "daqp:c_api=false", "piqp:sparse=true"}
    rhos = (1.0, 10.0, 100.0) if "rho" in REGISTRY["rnn"].options else (1.0,)
    specs |= {f"rnn:k0={k0},rho={rho}" for k0 in (1e2, 1e3, 1e4, 1e6) for rho in rhos}
    colors = {s: np.array(to_rgb(backend_color(s))) for s in specs}
    assert len({backend_color(s) for s in specs}) > 20
    same = {backend_color(s) for s in ("rnn", "rnn:k0=100000.0", "rnn:k0=1e5")}
    assert len(same) == 1 and backend_color("rnn:k0=1e3") == backend_color("rnn:k0=1000.0")
    for a in specs:
        for b in specs:
            if a < b and backend_color(a) != backend_color(b):
                assert np.linalg.norm(colors[a] - colors[b]) > 0.1, (a, b)
    assert backend_color("clarabel") == "#e377c2"  # pinned: the same in every run


def test_paper_panels(trace: Trace, tmp_path: Path) -> None:
    fig = Figure()
    assert paper_panels(trace, fig=fig) is fig
    _saved(fig, tmp_path / "paper")
    distance = fig.axes[1]
    assert distance.get_yscale() == "symlog"
    d0 = trace.scenario.d0
    line = distance.get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), trace.min_point_distance - d0)
    assert fig.legends and not any(ax.get_legend() for ax in fig.axes)  # legend below panels


def test_panels_without_multipliers(trace: Trace, tmp_path: Path) -> None:
    silent = dataclasses.replace(trace, max_multiplier=np.full(trace.n_steps, np.nan))
    _saved(paper_panels(silent), tmp_path / "paper")
    both = {"rnn-converged": trace, "daqp": silent}
    fig = compare_panels(both)
    _saved(fig, tmp_path / "compare")
    colors = _line_colors(fig)
    assert colors["daqp"] == backend_color("daqp")
    assert colors["rnn-converged"] == backend_color("rnn-converged")


def test_k0_comparison(trace: Trace, tmp_path: Path) -> None:
    """Panel (c) shows every curve (autoscaled, unlike a fixed 0 .. 4 d0 axis)."""
    far = dataclasses.replace(trace, min_point_distance=trace.min_point_distance + 0.15)
    runs = {"rnn:k0=1000.0": far, "rnn:k0=10000.0": trace}
    fig = k0_comparison(runs)
    _saved(fig, tmp_path / "k0")
    assert _line_colors(fig)["rnn:k0=1000.0"] == backend_color("rnn:k0=1000.0")
    panel = fig.axes[2]
    lo, hi = panel.get_ylim()
    for line in panel.get_lines():
        y = np.asarray(line.get_ydata(), float)
        assert (y[np.isfinite(y)] >= lo).all() and (y[np.isfinite(y)] <= hi).all()
    assert hi >= far.min_point_distance.max() - trace.scenario.d0


def test_runtime_distribution(trace: Trace, tmp_path: Path) -> None:
    times = {
        "rnn-converged": trace.solve_ns / 1e3,
        "osqp": np.array([5.0, 7.0, np.nan, 0.0, 9.0]),
        "empty": np.array([np.nan]),
    }
    fig = runtime_distribution(times, "solve time")
    _saved(fig, tmp_path / "rt")
    faces = {to_hex(p.get_facecolor()[:3]) for p in fig.axes[0].patches}
    assert faces == {backend_color("osqp"), backend_color("rnn-converged")}
    with pytest.raises(ValueError, match="no backend"):
        runtime_distribution({"empty": np.array([np.nan])}, "none")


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
    fig = Figure(layout="constrained")
    ax = fig.subplots()
    assert scaling(table, period_us=1000.0, ax=ax) is fig
    _saved(fig, tmp_path / "scaling")
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert to_hex(lines["osqp"].get_color()) == backend_color("osqp")
    period = lines["control period 1000 µs"]
    assert set(period.get_ydata()) == {1000.0}
    with pytest.raises(ValueError, match="step_us_p95"):
        scaling(table.drop(columns="step_us_p95"))


def test_gif_discs_follow_the_critical_points(trace: Trace) -> None:
    sc = trace.scenario
    fig = Figure()
    ax = fig.subplots()
    discs = _discs(ax, sc, trace.q[-1])
    np.testing.assert_allclose(
        discs.get_offsets(), sc.arms.forward(trace.q[-1]).points.reshape(-1, 2)
    )
    assert np.allclose(discs._widths, sc.d0 / 2)  # EllipseCollection keeps half-widths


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


def test_figure_names_stay_apart_after_sanitising(tmp_path: Path) -> None:
    """'a b.toml' and 'a_b.toml' were one figure file (the second overwrote the first); names
    of every length stay under the file system's 255 bytes, and safe ones read as written."""
    from scara_qp.study.publish import figure_path

    names = ["a b.toml", "a_b.toml", "a/b.toml", "a\u00e9b.toml", "x" * 300, "x" * 301]
    paths = [figure_path(tmp_path, n, "points", "daqp") for n in names]
    assert len(set(paths)) == len(paths)
    assert all(len(p.name.encode()) + len(".png") <= 255 and p.parent == tmp_path for p in paths)
    assert paths[1].name == "a_b.toml_points_daqp"

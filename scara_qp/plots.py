"""Figures of runs and benchmarks: the paper's panels, the k0 comparison, solve-time
distributions, scaling with N, and every backend of one scenario overlaid. PNG via Agg.

Every function draws on a fresh matplotlib Figure (no pyplot, no global state), writes one PNG
at DPI dots per inch and returns its path. Distances and paths are in [m], times in [s],
solve and step times in [us].
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter, NullLocator

from .kinematics import Arms
from .simulate import Trace

DPI = 130
PAGE = 7.2  # [in] figure width of a two-column page
COLUMN = 3.5  # [in] figure width of one column
ERROR_FLOOR = 1e-7  # [m] tracking errors are clipped to this on log axes
SNAPSHOTS = 4  # evenly spaced steps (the last dropped) at which the paths panel draws arms


def color(k: int) -> str:
    """The k-th colour of matplotlib's default cycle (one per robot or per backend)."""
    return f"C{k % 10}"


ARM_STYLE: dict[str, Any] = {
    "lw": 3.5,
    "marker": "o",
    "ms": 4,
    "mfc": "k",
    "mec": "k",
    "solid_capstyle": "round",
    "zorder": 3,
}


class Robots:
    """Artists of N arms on one axes: links as thick lines, joints as dots, bases as squares.

    Drawn at joint angles q (N, 2) [rad]; `update` moves them (for animations); `artists`
    are all of them.
    """

    def __init__(
        self, ax: Axes, arms: Arms, q: np.ndarray, colors: Sequence[str], alpha: float = 1.0
    ) -> None:
        self.arms = arms
        pts = arms.forward(q).points
        self.links = [
            ax.plot(*p.T, color=c, alpha=alpha, **ARM_STYLE)[0]
            for p, c in zip(pts, colors, strict=True)
        ]
        bases = ax.plot(*arms.bases.T, "s", color="k", ms=7, alpha=alpha, zorder=4)[0]
        self.artists: list[Line2D] = [*self.links, bases]

    def update(self, q: np.ndarray) -> list[Line2D]:
        """Move the arms to q (N, 2) [rad]; returns the changed artists."""
        for line, p in zip(self.links, self.arms.forward(q).points, strict=True):
            line.set_data(p[:, 0], p[:, 1])
        return self.links


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _describe(trace: Trace) -> str:
    """'scenario, model M' for titles."""
    return f"{trace.scenario.name}, model {trace.scenario.model}"


def _workspace(ax: Axes) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _styles(k: int, overlaid: bool) -> list[dict[str, Any]]:
    """Line styles of k lines, one colour each; overlaid runs get widths falling from 2.6 to
    1.2 points in order, so a run hidden under a later, near-equal one stays visible."""
    widths = np.linspace(2.6, 1.2, k) if overlaid and k > 1 else np.full(k, 1.3)
    return [{"color": color(i), "lw": float(w)} for i, w in enumerate(widths)]


def references(ax: Axes, ref: np.ndarray) -> None:
    """Reference paths ref (S, N, 2) [m] of N robots, dashed black over the end-effector paths,
    one legend entry."""
    for i in range(ref.shape[1]):
        label = "reference" if i == 0 else None
        ax.plot(*ref[:, i].T, "--", color="k", lw=1, zorder=2.5, label=label)


def _paths(ax: Axes, trace: Trace, styles: Sequence[dict], labels: Sequence[str | None]) -> None:
    """End-effector paths of every robot of one run (one style and label per robot), solid."""
    for i, (style, label) in enumerate(zip(styles, labels, strict=True)):
        ax.plot(*trace.ee[:, i].T, "-", label=label, **style)


DISTANCE_STYLES = (
    ("min_point_distance", "-", "min point distance"),
    ("min_link_clearance", ":", "min link clearance"),
)


def _distances(ax: Axes, runs: dict[str, Trace], styles: Sequence[dict]) -> None:
    """Min point distance (solid) and min link clearance (dotted) [m] of each run, the d0 line."""
    for trace, style in zip(runs.values(), styles, strict=True):
        for key, ls, _ in DISTANCE_STYLES:
            ax.plot(trace.t, getattr(trace, key), ls=ls, **style)
    d0 = next(iter(runs.values())).scenario.d0
    ax.axhline(d0, color="r", lw=1, ls="--")
    handles = [Line2D([], [], color="k", ls=ls, label=text) for _, ls, text in DISTANCE_STYLES]
    handles.append(Line2D([], [], color="r", ls="--", label=f"d0 = {d0:g} m"))
    ax.legend(handles=handles, fontsize="small")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")


def _closest_approach(ax: Axes, runs: dict[str, Trace], styles: Sequence[dict]) -> None:
    """Min point distance [m] of each run, zoomed on 0 .. 4 d0 (where safety is decided)."""
    d0 = next(iter(runs.values())).scenario.d0
    for label, trace, style in zip(runs, runs.values(), styles, strict=True):
        ax.plot(trace.t, trace.min_point_distance, label=label, **style)
    ax.axhline(d0, color="r", lw=1, ls="--", label=f"d0 = {d0:g} m")
    ax.set_ylim(0.0, 4 * d0)
    ax.legend(fontsize="small", loc="upper right")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("min point distance [m]")


def _multipliers(ax: Axes, runs: dict[str, Trace], styles: Sequence[dict]) -> None:
    """Largest constraint multiplier of each run against time (gaps where none reported)."""
    for (label, trace), style in zip(runs.items(), styles, strict=True):
        missing = bool(np.isnan(trace.max_multiplier).all())
        ax.plot(
            trace.t,
            trace.max_multiplier,
            label=f"{label} (none reported)" if missing else label,
            **style,
        )
    ax.legend(fontsize="small")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max multiplier λ [-]")


def _errors(
    ax: Axes, t: np.ndarray, errors: np.ndarray, styles: Sequence[dict], labels: Sequence[str]
) -> None:
    """Tracking errors (S, K) [m] against t (S,) [s], one line per column, log scale."""
    for e, style, label in zip(errors.T, styles, labels, strict=True):
        ax.plot(t, np.maximum(e, ERROR_FLOOR), label=label, **style)
    ax.set_yscale("log")
    ax.legend(fontsize="small")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error ‖r − r_d‖ [m]")


def _worst_errors(traces: dict[str, Trace]) -> np.ndarray:
    """(S, K) [m] the largest tracking error over robots of each of K runs of S steps each."""
    return np.stack([tr.tracking_error.max(axis=1) for tr in traces.values()], axis=1)


def _letter(axes: Sequence[Axes]) -> None:
    for ax, letter in zip(axes, "abcd", strict=False):
        ax.set_title(f"({letter})", loc="left", fontsize="medium")
        ax.grid(alpha=0.3)


def _four_panels(title: str) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(PAGE, 6.2), layout="constrained")
    axes = fig.subplots(2, 2)
    _letter(axes.flat)
    fig.suptitle(title)
    return fig, axes


def _snapshots(trace: Trace) -> np.ndarray:
    """Steps at which the paths panel draws the arms: evenly spaced from the start, and the
    step of the closest approach (min point distance)."""
    even = np.linspace(0, trace.n_steps - 1, SNAPSHOTS)[:-1].astype(int)
    return np.unique(np.append(even, np.argmin(trace.min_point_distance)))


def paper_panels(trace: Trace, path: Path) -> Path:
    """The paper's Figs. 4/6 for one run: (a) end-effector paths against the references with the
    arms at 3-4 instants (lighter is earlier), (b) min point distance and link clearance with
    d0, (c) max multiplier, (d) tracking error of each robot (log)."""
    sc, n = trace.scenario, trace.scenario.n_robots
    fig, (top, bottom) = _four_panels(f"{_describe(trace)}, backend {trace.backend}")
    robots = _styles(n, overlaid=False)
    ax = top[0]
    steps = _snapshots(trace)
    for k, alpha in zip(steps, np.linspace(0.2, 0.8, steps.size), strict=True):
        Robots(ax, sc.arms, trace.q[k], [s["color"] for s in robots], alpha=alpha)
    references(ax, trace.ref)
    _paths(ax, trace, robots, [f"robot {i}" for i in range(n)])
    times = ", ".join(f"{trace.t[k]:.3g}" for k in steps)
    ax.plot([], [], color="grey", label=f"arms at t = {times} s", **ARM_STYLE)
    ax.legend(fontsize="x-small")
    _workspace(ax)
    one = {trace.backend: trace}
    _distances(top[1], one, [{"color": "k", "lw": 1.3}])
    _multipliers(bottom[0], one, [{"color": "k", "lw": 1.3}])
    _errors(bottom[1], trace.t, trace.tracking_error, robots, [f"robot {i}" for i in range(n)])
    return _save(fig, path)


def compare_panels(traces: dict[str, Trace], path: Path) -> Path:
    """The four panels with every backend of one scenario overlaid, one colour per backend
    (earlier ones wider): (a) end-effector paths and the arms at the start, (b) distances with
    d0, (c) max multiplier, (d) max tracking error over robots."""
    first = next(iter(traces.values()))
    n = first.scenario.n_robots
    styles = _styles(len(traces), overlaid=True)
    fig, (top, bottom) = _four_panels(f"{_describe(first)}: {len(traces)} backends")
    ax = top[0]
    Robots(ax, first.scenario.arms, first.q[0], ["0.6"] * n, alpha=0.5)
    references(ax, first.ref)
    for (label, trace), style in zip(traces.items(), styles, strict=True):
        _paths(ax, trace, [style] * n, [label] + [None] * (n - 1))
    ax.legend(fontsize="x-small")
    _workspace(ax)
    _distances(top[1], traces, styles)
    _multipliers(bottom[0], traces, styles)
    _errors(bottom[1], first.t, _worst_errors(traces), styles, list(traces))
    bottom[1].set_ylabel("max tracking error over robots [m]")
    return _save(fig, path)


def k0_comparison(traces: dict[str, Trace], path: Path) -> Path:
    """The paper's Fig. 5, plus safety: (a) max multiplier, (b) max tracking error over robots
    and (c) the distances with the d0 line, against time, for several RNN gains; keys are
    labels such as 'k0=1e3'. Where the barrier binds, (c) shows what a slow network costs."""
    first = next(iter(traces.values()))
    styles = _styles(len(traces), overlaid=True)
    fig = Figure(figsize=(PAGE, 3.0), layout="constrained")
    axes = fig.subplots(1, 3)
    _letter(axes)
    _multipliers(axes[0], traces, styles)
    _errors(axes[1], first.t, _worst_errors(traces), styles, list(traces))
    axes[1].set_ylabel("max tracking error over robots [m]")
    _closest_approach(axes[2], traces, styles)
    fig.suptitle(f"{_describe(first)}: RNN gain k0 (backend {first.backend.partition(':')[0]})")
    return _save(fig, path)


def _plain_log(axis: Axis) -> None:
    """Log-axis ticks at 1, 2, 5 per decade, written as plain numbers."""
    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def runtime_distribution(times: dict[str, np.ndarray], path: Path, title: str) -> Path:
    """Solve-time distribution [us] of each backend as horizontal box plots on a log axis,
    fastest median on top, the median written beside each box. Non-positive and non-finite
    samples are dropped; backends left without samples are left out."""
    samples = {k: np.asarray(v, dtype=float) for k, v in times.items()}
    samples = {k: v[np.isfinite(v) & (v > 0)] for k, v in samples.items()}
    samples = {k: v for k, v in samples.items() if v.size}
    if not samples:
        raise ValueError("runtime_distribution: no backend has a positive finite time")
    names = sorted(samples, key=lambda k: np.median(samples[k]), reverse=True)
    data = [samples[k] for k in names]
    fig = Figure(figsize=(COLUMN * 1.6, 1.2 + 0.42 * len(names)), layout="constrained")
    ax = fig.subplots()
    ax.boxplot(
        data,
        orientation="horizontal",
        whis=(1, 99),
        showfliers=False,
        widths=0.6,
        tick_labels=names,
        medianprops={"color": "C1", "lw": 2},
    )
    for y, v in enumerate(data, start=1):
        ax.annotate(
            f"{np.median(v):.3g} µs",
            (np.percentile(v, 99), y),
            xytext=(6, 0),
            textcoords="offset points",
            va="center",
            fontsize="small",
        )
    ax.set_xscale("log")
    _plain_log(ax.xaxis)
    ax.margins(x=0.15)
    ax.grid(axis="x", which="both", alpha=0.3)
    ax.set_xlabel("solve time [µs]")
    fig.legend(
        loc="outside lower center",
        ncols=2,
        handles=[
            Line2D([], [], color="C1", lw=2, label="median"),
            Line2D([], [], color="k", lw=1, label="box p25–p75, whiskers p1–p99"),
        ],
        fontsize="x-small",
    )
    ax.set_title(title)
    return _save(fig, path)


SCALING_COLUMNS = ("backend", "n_robots", "step_us_median", "step_us_p95")


def scaling(table: pd.DataFrame, path: Path) -> Path:
    """Whole-step time [us] against the number of robots N, one line per backend: the median
    with a band up to p95, log-log axes. Columns: SCALING_COLUMNS."""
    missing = [c for c in SCALING_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"scaling table lacks columns {missing}; needs {list(SCALING_COLUMNS)}")
    fig = Figure(figsize=(COLUMN * 1.5, 3.8), layout="constrained")
    ax = fig.subplots()
    for k, (name, rows) in enumerate(table.sort_values("n_robots").groupby("backend", sort=True)):
        n, med, p95 = (rows[c].to_numpy(float) for c in SCALING_COLUMNS[1:])
        ax.plot(n, med, "-o", color=color(k), ms=4, label=name)
        ax.fill_between(n, med, p95, color=color(k), alpha=0.15, lw=0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    sizes = np.unique(table["n_robots"].to_numpy(int))
    ax.set_xticks(sizes, [str(s) for s in sizes])
    ax.xaxis.set_minor_locator(NullLocator())
    ax.grid(which="both", alpha=0.3)
    ax.set_xlabel("number of robots N")
    ax.set_ylabel("step time [µs] (median, band to p95)")
    ax.legend(fontsize="small")
    ax.set_title("Speed and scale: step time against N")
    return _save(fig, path)

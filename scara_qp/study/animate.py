"""Animation of a written run: the arms moving, their end-effector trails and reference paths."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.collections import EllipseCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from ..core.errors import ConfigError
from ..model.scenario import Scenario, validate
from .plots import Robots, color, references

TRACE_FIELDS = ("step", "t", "robot", "q1", "q2", "x", "y", "x_ref", "y_ref")
DPI = 90  # [dots/in] GIF frames are smaller than the PNG figures


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(str(path), "", "missing: a run folder holds trace.csv and summary.json")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(str(path), "", f"not valid JSON: {e}") from None
    if not isinstance(data, dict) or not isinstance(data.get("scenario"), dict):
        raise ConfigError(str(path), "scenario", "missing: summary.json has no scenario table")
    return data


def _read_trace(path: Path, n_robots: int, n_steps: int) -> dict[str, np.ndarray]:
    """trace.csv as arrays (S, N) per column of TRACE_FIELDS, rows ordered by step and robot;
    it must hold every one of the n_steps steps, with finite numbers only."""
    if not path.is_file():
        raise ConfigError(str(path), "", "missing: a run folder holds trace.csv and summary.json")
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError) as e:
        raise ConfigError(str(path), "", f"not a readable CSV: {e}") from None
    missing = [c for c in TRACE_FIELDS if c not in table.columns]
    if missing:
        raise ConfigError(str(path), missing[0], f"column missing; needs {', '.join(TRACE_FIELDS)}")
    table = table.sort_values(["step", "robot"])
    robot = table["robot"].to_numpy()
    if (
        not robot.size
        or robot.size % n_robots
        or (robot != np.resize(np.arange(n_robots), robot.size)).any()
    ):
        raise ConfigError(
            str(path), "robot", f"needs one row per step for each of {n_robots} robots"
        )
    for c in TRACE_FIELDS:
        values = pd.to_numeric(table[c], errors="coerce").to_numpy(float)
        if not np.isfinite(values).all():
            line = int(np.argmin(np.isfinite(values))) + 2  # the header is line 1
            raise ConfigError(
                str(path), c, f"line {line} is not a finite number (a cut or edited file?)"
            )
    steps = table["step"].to_numpy(float).reshape(-1, n_robots)
    if steps.shape[0] != n_steps or (steps != np.arange(n_steps)[:, None]).any():
        raise ConfigError(
            str(path),
            "step",
            f"must hold steps 0 to {n_steps - 1} (the run's {n_steps} steps, from summary.json), "
            f"found {steps.shape[0]} rows per robot (a cut or edited file?)",
        )
    return {c: table[c].to_numpy(float).reshape(-1, n_robots) for c in TRACE_FIELDS}


def load_run(run_dir: Path) -> tuple[Scenario, str, dict[str, np.ndarray]]:
    """The Scenario, the backend spec and the trace columns (S, N) of a run folder; raises
    ConfigError."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(str(run_dir), "", "no such run folder (expected trace.csv, summary.json)")
    source = run_dir / "summary.json"
    data = _read_json(source)
    sc = validate(data["scenario"], str(source))
    trace = _read_trace(run_dir / "trace.csv", sc.n_robots, sc.n_steps)
    return sc, str(data.get("backend", "?")), trace


def _freeze(fig: Figure, ax: Axes, moving: list[Artist]) -> None:
    """Render everything but `moving` once into a background image and hide it, so that each
    frame draws only the moving artists (ticks, labels and legend cost most of a frame)."""
    fig.draw_without_rendering()  # lay out once: the frames move artists, not the axes
    fig.set_layout_engine("none")
    for artist in moving:
        artist.set_visible(False)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="rgba", dpi=DPI)
    width, height = fig.canvas.get_width_height()  # [px] at the figure's dpi, DPI
    background = np.frombuffer(buffer.getbuffer(), np.uint8).reshape(height, width, 4)
    for artist in [*fig.get_children(), *ax.get_children()]:
        artist.set_visible(artist is ax or artist in moving)
    fig.figimage(background, origin="upper", zorder=-1)


def fit_title(fig: Figure, ax: Axes, text: str, smallest: float = 5.0) -> None:
    """ax's title, its font shrunk (to `smallest` pt at least) until it lies inside the figure
    (a long backend spec would run off a 6 in frame)."""
    title = ax.set_title(text, fontsize="medium")
    for _ in range(8):
        fig.draw_without_rendering()
        box, canvas = title.get_window_extent(), fig.bbox
        inside = box.x0 >= canvas.x0 and box.x1 <= canvas.x1 and box.y1 <= canvas.y1
        if inside or title.get_fontsize() <= smallest:
            return
        scale = min(canvas.width / box.width, 1.0) * 0.95
        title.set_fontsize(max(smallest, title.get_fontsize() * scale))


def _discs(ax: Axes, sc: Scenario, q: np.ndarray) -> EllipseCollection:
    """Discs of diameter d0 (plus 2 r for capsules) around every critical point at q (N, 2)
    [rad]: two discs of different robots overlap exactly when the points are closer than the
    clearance the barrier keeps."""
    D = sc.d0 + (2 * sc.link_radius if sc.model == "capsules" else 0.0)
    points = sc.arms.forward(q).points.reshape(-1, 2)
    discs = EllipseCollection(
        D,
        D,
        0.0,
        units="xy",
        offsets=points,
        offset_transform=ax.transData,
        facecolors="none",
        edgecolors=np.repeat([to_rgba(color(i), 0.7) for i in range(sc.n_robots)], 3, axis=0),
        linewidths=0.8,
        zorder=3.5,
    )
    ax.add_collection(discs)
    ax.plot([], [], "o", mfc="none", mec="0.3", label=f"d0 = {D:g} m discs")
    return discs


def animate_run(run_dir: Path, out: Path, fps: int = 20, max_frames: int = 200) -> Path:
    """Write a GIF of a run folder (trace.csv, summary.json) to out and return its path.

    At most max_frames frames, evenly spaced over the run's steps, played at fps frames/s.
    """
    sc, backend, tr = load_run(run_dir)
    S, N = tr["t"].shape
    frames = np.unique(np.linspace(0, S - 1, min(S, max_frames)).round().astype(int))
    q = np.stack([tr["q1"], tr["q2"]], axis=-1)  # (S, N, 2) [rad]
    ee = np.stack([tr["x"], tr["y"]], axis=-1)  # (S, N, 2) [m]
    colors = [color(i) for i in range(N)]

    fig = Figure(figsize=(6.0, 4.0), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    references(ax, np.stack([tr["x_ref"], tr["y_ref"]], axis=-1))
    trails = [
        ax.plot([], [], "-", color=c, lw=1.4, label=f"robot {i}")[0] for i, c in enumerate(colors)
    ]
    robots = Robots(ax, sc.arms, q[0], colors)
    discs = _discs(ax, sc, q[0])
    points = np.concatenate([sc.arms.forward(q[k]).points.reshape(-1, 2) for k in frames])
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = 0.05 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + 3 * pad)  # room for the clock and the legend
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper right")
    fit_title(fig, ax, f"{sc.name} [{sc.model}]\n{backend}")
    clock = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top")
    _freeze(fig, ax, [*robots.artists, *trails, clock, discs])

    def draw(k: int) -> list:
        for i, trail in enumerate(trails):
            trail.set_data(ee[: k + 1, i, 0], ee[: k + 1, i, 1])
        clock.set_text(f"t = {tr['t'][k, 0]:.2f} s")
        discs.set_offsets(sc.arms.forward(q[k]).points.reshape(-1, 2))
        return [*robots.update(q[k]), *trails, clock, discs]

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    FuncAnimation(fig, draw, frames=frames, blit=False).save(
        out, writer=PillowWriter(fps=fps), dpi=DPI
    )
    return out

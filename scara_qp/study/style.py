"""The paper style every figure is drawn in: the widths of a two-column page, text no smaller
than 7 pt, and fonts embedded as TrueType (pdf.fonttype 42), which journals' PDF checkers accept
where they reject matplotlib's default Type 3 fonts.

Figures are drawn at their printed size, so a 7 pt label is 7 pt on paper: `figure(width,
height)` makes one inside `paper()` (matplotlib's rc_context with RC), and `styled` runs a plot
function inside it, so every artist it makes and every `save` of it gets the style.
"""

from __future__ import annotations

import functools
import textwrap
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Literal, ParamSpec, TypeVar

import matplotlib
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

COLUMN = 3.5  # [in] width of one column of a two-column page (IEEE)
PAGE = 7.16  # [in] width of the text of a two-column page, both columns (IEEE)
WIDTHS = {"column": COLUMN, "page": PAGE}
Width = Literal["column", "page"] | float
DPI = 300  # [dots/in] of raster formats at the printed size
TEXT_PT = 8.0  # [pt] labels and titles
SMALL_PT = 7.0  # [pt] tick labels, legends, annotations: the smallest text of any figure
RC: dict[str, Any] = {
    "pdf.fonttype": 42,  # TrueType, embedded (not Type 3)
    "ps.fonttype": 42,
    "svg.fonttype": "path",
    "font.family": "DejaVu Sans",
    "mathtext.fontset": "dejavusans",
    "font.size": TEXT_PT,
    "axes.titlesize": TEXT_PT,
    "axes.labelsize": TEXT_PT,
    "figure.titlesize": TEXT_PT,
    "xtick.labelsize": SMALL_PT,
    "ytick.labelsize": SMALL_PT,
    "legend.fontsize": SMALL_PT,
    "legend.title_fontsize": SMALL_PT,
    "axes.linewidth": 0.6,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.0,
    "lines.markersize": 4.0,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "legend.handlelength": 1.8,
    "legend.borderaxespad": 0.3,
    "savefig.dpi": DPI,
    "figure.dpi": 100,
    "svg.hashsalt": "scara-qp",  # fixed SVG element ids: the same figure is the same bytes
}

P = ParamSpec("P")
R = TypeVar("R")


@contextmanager
def paper() -> Iterator[None]:
    """matplotlib's settings set to RC within the block (restored after it)."""
    with matplotlib.rc_context(RC):
        yield


def styled(func: Callable[P, R]) -> Callable[P, R]:
    """func run inside paper(): the artists it makes get the paper style."""

    @functools.wraps(func)
    def run(*args: P.args, **kwargs: P.kwargs) -> R:
        with paper():
            return func(*args, **kwargs)

    return run


def inches(width: Width) -> float:
    """A figure width [in]: 'column' (COLUMN), 'page' (PAGE) or a number of inches."""
    if isinstance(width, str):
        if width not in WIDTHS:
            raise ValueError(f"figure width {width!r}: 'column', 'page' or inches")
        return WIDTHS[width]
    if not width > 0:
        raise ValueError(f"figure width {width!r}: must be positive [in]")
    return float(width)


@styled
def figure(width: Width, height: float) -> Figure:
    """A new Figure width (inches, see `inches`) by height [in], laid out by constrained
    layout."""
    return Figure(figsize=(inches(width), height), layout="constrained")


def wrap(text: str, width: float, size: float = TEXT_PT) -> str:
    """text broken into lines that fit width [in] at size [pt] (DejaVu Sans averages under
    0.6 em a character)."""
    return textwrap.fill(text, max(12, int(width * 72 / (0.6 * size))), break_on_hyphens=False)


def fit_legend(fig: Figure, handles: list, labels: list[str], grow: bool = False) -> None:
    """One figure legend below the axes with as many columns as fit the figure's width; grow:
    the figure made taller by the legend's height (for a figure the plot function made, so the
    axes keep their size however many entries there are)."""
    width = fig.bbox.width
    for ncols in range(len(labels), 0, -1):
        legend = fig.legend(handles, labels, loc="outside lower center", ncols=ncols)
        box = legend.get_window_extent()
        if ncols == 1 or box.width <= 0.98 * width:
            break
        legend.remove()
    if grow:
        fig.set_figheight(fig.get_figheight() + box.height / fig.dpi)


LABEL_IN = 0.42  # [in] room along an axis for one tick label and the gap to the next


def log_ticks(ax: Axes, which: str = "x") -> None:
    """Plain-number ticks on a log axis of ax, as many as fit its drawn length: at 1, 2 and 5
    per decade, else at every decade, else at every k-th decade."""
    fig = ax.get_figure()
    fig.draw_without_rendering()  # the layout, for the axes' size
    box = ax.get_window_extent()
    length = (box.width if which == "x" else box.height) / fig.dpi
    axis = ax.xaxis if which == "x" else ax.yaxis
    lo, hi = sorted(axis.get_view_interval())
    room = max(2, int(length / LABEL_IN))
    locator = LogLocator(subs=(1.0, 2.0, 5.0))
    ticks = locator.tick_values(lo, hi)
    if ((ticks >= lo) & (ticks <= hi)).sum() > room:
        locator = LogLocator(numticks=room)
    axis.set_major_locator(locator)
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())

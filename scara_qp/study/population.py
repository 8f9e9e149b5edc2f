"""Statistics of sweep rows over a scenario population, per grid point (population, variant,
model, backend spec, profile): safety and link-clearance rates, violation depths, tracking,
times, fallbacks and barrier activity, each rate and median with its 95% bootstrap interval.

A run is safe when its guarded distance (link clearance for capsules, else the critical-point
distance) never goes below d0 - SAFETY_TOL; a run that raised counts as unsafe and failed.
Accuracy metrics come from repeat 0, times from the timing repeats.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from ..simulation.metrics import SAFETY_TOL
from . import stats
from .report import DASH, Table, fmt, slug

POINT = ["population", "variant", "model", "backend", "profile"]
RUN_COLUMNS = [
    "group", "population", "scenario", "variant", "model", "backend", "profile", "repeat",
    "timing_valid", "n_robots", "d0", "min_guarded_distance", "min_link_clearance",
    "guarded_margin", "link_margin", "safe", "link_safe", "guarded_violation_depth",
    "link_violation_depth", "tracking_rms", "solve_us_median", "solve_us_p99", "solve_us_max",
    "step_us_median", "step_us_p99", "step_us_max", "fallback_fraction", "active_fraction",
    "success_rate", "error",
]  # fmt: skip


def per_run(df: pd.DataFrame) -> pd.DataFrame:
    """One line per population run with the columns the statistics use (population_runs.csv):
    margins [m] = distance - d0, safe / link_safe flags, fallback and active-step fractions."""
    rows = df[df["population"].fillna("") != ""].copy()
    failed = rows["error"].fillna("") != ""
    for col in [*RUN_COLUMNS, "fallbacks", "steps", "active_steps"]:
        if col not in rows:  # a table where every run failed has no metric columns
            rows[col] = np.nan
    rows["guarded_margin"] = rows["min_guarded_distance"] - rows["d0"]
    rows["link_margin"] = rows["min_link_clearance"] - rows["d0"]
    rows["safe"] = ~failed & (rows["guarded_margin"] >= -SAFETY_TOL)
    rows["link_safe"] = ~failed & (rows["link_margin"] >= -SAFETY_TOL)
    rows["fallback_fraction"] = rows["fallbacks"] / rows["steps"]
    rows["active_fraction"] = rows["active_steps"] / rows["steps"]
    return rows[RUN_COLUMNS].reset_index(drop=True)


def statistics(runs: pd.DataFrame) -> pd.DataFrame:
    """One line per grid point: n runs and, for each statistic, value / low / high columns
    (population.csv). Rates: safe, link_safe, fallback (mean step share), active (mean step
    share); medians: tracking_rms, guarded_violation_depth, solve/step median and p99 (medians
    over runs of each run's own); plus tracking IQR, the largest depth and the largest step."""
    lines = []
    for point, part in runs.groupby(POINT, sort=False, dropna=False):
        acc = part[part["repeat"] == 0]
        tim = part[part["timing_valid"].astype(bool) & (part["error"].fillna("") == "")]
        ok = acc[acc["error"].fillna("") == ""]
        line = dict(zip(POINT, point, strict=True)) | {"runs": len(acc), "timed": len(tim)}
        est = {
            "safe": stats.rate(acc["safe"].to_numpy(bool)),
            "link_safe": stats.rate(acc["link_safe"].to_numpy(bool)),
            "depth": stats.median(ok["guarded_violation_depth"]),
            "tracking": stats.median(ok["tracking_rms"]),
            "fallback": stats.bootstrap(ok["fallback_fraction"], np.mean),
            "active": stats.bootstrap(ok["active_fraction"], np.mean),
            "solve": stats.median(tim["solve_us_median"]),
            "solve_p99": stats.median(tim["solve_us_p99"]),
            "step": stats.median(tim["step_us_median"]),
            "step_p99": stats.median(tim["step_us_p99"]),
        }
        for name, e in est.items():
            line |= {name: e.value, f"{name}_low": e.low, f"{name}_high": e.high}
        lo, hi = stats.iqr(ok["tracking_rms"])
        line |= {
            "tracking_q1": lo,
            "tracking_q3": hi,
            "depth_max": float(ok["guarded_violation_depth"].max()) if len(ok) else np.nan,
            "solve_max": float(tim["solve_us_max"].max()) if len(tim) else np.nan,
            "step_max": float(tim["step_us_max"].max()) if len(tim) else np.nan,
            "unsafe_bound": stats.rule_of_three(len(acc)) if est["safe"].value == 1 else np.nan,
        }
        lines.append(line)
    return pd.DataFrame(lines)


def _cell(line: pd.Series, name: str, scale: float = 1.0, percent: bool = False) -> str:
    e = stats.Estimate(line[name], line[f"{name}_low"], line[f"{name}_high"], int(line["runs"]))
    text = e.text(scale, percent=percent)
    return DASH if text == "-" else text


HEADER = [
    "backend", "runs", "safe", "links ≥ d0", "depth med. [mm]", "depth max [mm]",
    "tracking RMS med. [mm] (IQR)", "solve med. [µs]", "solve p99 [µs]", "step med. [µs]",
    "step max [µs]", "fallback steps", "active steps",
]  # fmt: skip
KEYS = [
    "backend", "runs", "safe", "link_safe", "depth", "depth_max", "tracking", "solve",
    "solve_p99", "step", "step_max", "fallback", "active",
]  # fmt: skip
PAPER_KEYS = ("runs", "safe", "link_safe", "depth_max", "tracking", "step")


def name(population: str, model: str, profile: str, variant: str) -> str:
    """A population table's short name: 'pop-random100-points' for '100 random-N (...)'."""
    m = re.match(r"(\d+) ([a-z]+)", population)
    pop = f"{m[2]}{m[1]}" if m else slug(population)[:16]
    parts = ["pop", pop, model, "" if profile == "default" else profile, slug(variant)]
    return "-".join(filter(None, parts))


def tables(stat: pd.DataFrame) -> list[Table]:
    """One table per (population, variant, model, profile): a line per backend spec."""
    out = []
    keys = ["population", "variant", "model", "profile"]
    for (pop, variant, model, profile), part in stat.groupby(keys, sort=False, dropna=False):
        rows = []
        for _, line in part.iterrows():
            few = 0 < line["timed"] != line["runs"]
            timed = f" (n = {int(line['timed'])})" if few else ""
            iqr = f" ({fmt(1e3 * line['tracking_q1'])}-{fmt(1e3 * line['tracking_q3'])})"
            tracking = _cell(line, "tracking", 1e3)
            rows.append(
                [
                    line["backend"],
                    str(int(line["runs"])),
                    _cell(line, "safe", percent=True),
                    _cell(line, "link_safe", percent=True),
                    _cell(line, "depth", 1e3),
                    fmt(1e3 * line["depth_max"]),
                    tracking + ("" if tracking == DASH else iqr),
                    _cell(line, "solve") + ("" if _cell(line, "solve") == DASH else timed),
                    _cell(line, "solve_p99"),
                    _cell(line, "step"),
                    fmt(line["step_max"]),
                    _cell(line, "fallback", percent=True),
                    _cell(line, "active", percent=True),
                ]
            )
        where = ", ".join(filter(None, [pop, model + " model", f"{profile} settings", variant]))
        caption = (
            f"Population: {where}. Value [95% bootstrap CI] over runs; safe: the guarded "
            f"distance never below d0 - {1e3 * SAFETY_TOL:g} mm; links ≥ d0: the true link "
            "clearance likewise; depth: d0 minus the closest guarded approach (0 when safe); "
            "times: medians over timed runs of each run's median / p99"
        )
        out.append(
            Table(
                caption, HEADER, rows, set(), name(pop, model, profile, variant), KEYS, PAPER_KEYS
            )
        )
    return out

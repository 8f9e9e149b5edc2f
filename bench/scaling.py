"""Target 4: whole-step time against the number of robots N for line-N and grid-N (cull on).

Each (family, N, backend) is one short closed-loop run of scara_qp.simulate (STEPS steps); the
step time is simulate's own step_ns (build + solve + apply + Euler + distances), summarised after
WARMUP steps. A run predicted to take more than `cap_s` (from a PROBE-step run, setup included)
is skipped, and so is every larger N of that backend and family; a run that would overrun the
study's total budget is skipped too. Every skip is a row with its reason.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable

import numpy as np
import pandas as pd

from scara_qp import Builder, simulate
from scara_qp.backends import make_backend

from .common import FAST, KIND, load, log_slope

FAMILIES = ("line", "grid")
SIZES = (2, 4, 8, 16, 32, 64, 128)
STEPS, WARMUP, PROBE = 300, 50, 5
SLOPE_FROM = 16  # the slope is fitted over N >= SLOPE_FROM
COLUMNS = [
    "family",
    "scenario",
    "backend",
    "kind",
    "exact",
    "n_robots",
    "steps",
    "step_us_median",
    "step_us_p95",
    "build_us_median",
    "solve_us_median",
    "solver_us_median",
    "rows_mean",
    "candidates",
    "active_mean",
    "fallback_steps",
    "run_s",
    "loop",
    "skipped",
]


def one_run(family: str, n: int, spec: str, steps: int, warmup: int) -> dict:
    """One closed-loop run and its row of the table."""
    name = f"{family}-{n}"
    sc = load(name, (f"duration={steps * 0.001:g}",))
    start = time.perf_counter()
    tr = simulate(sc, make_backend(spec))
    run_s = time.perf_counter() - start
    keep = slice(min(warmup, tr.n_steps - 1), None)
    step, own = tr.step_ns[keep] / 1e3, tr.solver_time[keep]
    return {
        "family": family,
        "scenario": name,
        **describe(spec),
        "n_robots": n,
        "steps": tr.n_steps,
        "step_us_median": float(np.median(step)),
        "step_us_p95": float(np.percentile(step, 95)),
        "build_us_median": float(np.median(tr.build_ns[keep]) / 1e3),
        "solve_us_median": float(np.median(tr.solve_ns[keep]) / 1e3),
        "solver_us_median": float(np.nanmedian(own) * 1e6) if np.isfinite(own).any() else np.nan,
        "rows_mean": float(tr.rows.mean()),
        "candidates": int(Builder(sc).n_candidates),
        "active_mean": float(tr.active.mean()),
        "fallback_steps": int((tr.fallback != 0).sum()),
        "run_s": run_s,
        "loop": tr.loop,
        "skipped": "",
    }


def _finite_or_inf(v: float) -> float:
    return float(v) if np.isfinite(v) else math.inf


def probe_s(family: str, n: int, spec: str, steps: int) -> float:
    """Predicted wall time [s] of a `steps`-step run from a PROBE-step one (setup included)."""
    sc = load(f"{family}-{n}", (f"duration={steps * 0.001:g}",))
    start = time.perf_counter()
    simulate(sc, make_backend(spec), steps=PROBE)
    return (time.perf_counter() - start) / PROBE * steps


def skipped_row(family: str, n: int, spec: str, reason: str) -> dict:
    row = dict.fromkeys(COLUMNS, np.nan)
    row.update(family=family, scenario=f"{family}-{n}", n_robots=n, skipped=reason)
    return row | describe(spec)


def describe(spec: str) -> dict:
    """backend, kind (KIND: dense, sparse, matrix-free) and whether it solves the QP exactly
    (to its tolerance; the rnn in tracking mode does not)."""
    try:
        exact = bool(make_backend(spec).exact)
    except Exception:  # a backend that cannot be made: its row says why (skipped)
        exact = None
    return {"backend": spec, "kind": KIND.get(spec, ""), "exact": exact}


def run(
    families=FAMILIES,
    sizes=SIZES,
    specs=FAST,
    steps: int = STEPS,
    warmup: int = WARMUP,
    cap_s: float = 20.0,
    budget_s: float = 170.0,
    progress: Callable[[str], None] = print,
) -> pd.DataFrame:
    """The scaling table (COLUMNS), one row per (family, N, backend), skipped ones included.
    Within each N the backends run fastest-first (by their time at the previous N), so a
    budget overrun drops the slowest."""
    start = time.perf_counter()
    rows: list[dict] = []
    for family in families:
        dropped: dict[str, str] = {}
        order = list(specs)
        for n in sizes:
            for spec in order:
                if spec in dropped:
                    rows.append(skipped_row(family, n, spec, dropped[spec]))
                    continue
                left = budget_s - (time.perf_counter() - start)
                try:
                    predicted = probe_s(family, n, spec, steps) if n >= 32 else 0.0
                    if predicted > cap_s:
                        reason = f"one run predicted {predicted:.0f} s > {cap_s:g} s at N = {n}"
                        dropped[spec] = reason
                        rows.append(skipped_row(family, n, spec, reason))
                        progress(f"  {family}-{n:<3d} {spec:18s} skipped: {reason}")
                        continue
                    if predicted > left:
                        reason = f"study budget: predicted {predicted:.0f} s, {left:.0f} s left"
                        rows.append(skipped_row(family, n, spec, reason))
                        progress(f"  {family}-{n:<3d} {spec:18s} skipped: {reason}")
                        continue
                    row = one_run(family, n, spec, steps, warmup)
                except Exception as error:  # a backend that breaks is a row, not a crash
                    last = traceback.format_exception_only(error)[-1].strip()
                    row = skipped_row(family, n, spec, f"error: {last}")
                rows.append(row)
                progress(
                    f"  {family}-{n:<3d} {spec:18s} step median {row['step_us_median']:9.1f} us"
                    f"  p95 {row['step_us_p95']:9.1f} us  rows {row['rows_mean']:6.1f}"
                    f"  run {row['run_s']:5.1f} s"
                )
            done = [r for r in rows if r["family"] == family and r["n_robots"] == n]
            speed = {r["backend"]: r["step_us_median"] for r in done}
            order.sort(key=lambda s, v=speed: _finite_or_inf(v.get(s, math.inf)))
    return pd.DataFrame(rows, columns=COLUMNS)


def slopes(table: pd.DataFrame, n_from: int = SLOPE_FROM) -> pd.DataFrame:
    """Log-log slope of the median step time against N over N >= n_from, per family and
    backend, and the N range it was fitted on."""
    out = []
    for (family, spec), g in table.groupby(["family", "backend"], sort=False):
        g = g[(g["n_robots"] >= n_from) & g["step_us_median"].notna()]
        n = g["n_robots"].to_numpy(float)
        out.append(
            {
                "family": family,
                "backend": spec,
                "slope": log_slope(n, g["step_us_median"].to_numpy(float)),
                "n_min": int(n.min()) if n.size else None,
                "n_max": int(n.max()) if n.size else None,
            }
        )
    return pd.DataFrame(out)


def winners(table: pd.DataFrame) -> pd.DataFrame:
    """The backend with the smallest median step time at each (family, N) of the table."""
    t = table[table["step_us_median"].notna()]
    idx = t.groupby(["family", "n_robots"])["step_us_median"].idxmin()
    return t.loc[idx, ["family", "n_robots", "backend", "step_us_median"]].reset_index(drop=True)

"""Tables of a sweep for a paper: per-scenario comparison (Markdown and booktabs LaTeX) and a
qpbenchmark-style ranking (success rate, shifted geometric means relative to the best)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..simulation.metrics import SAFETY_TOL
from .harness import CHECK_TOL, SHIFT_US, shifted_geomean

# Accuracy metrics come from the accuracy run (repeat 0), timings from the timing repeats.
ACCURACY = {
    "tracking_rms": ("tracking RMS [mm]", 1e3, "min"),
    "tracking_final_max": ("final-20% max [mm]", 1e3, "min"),
    "min_point_distance": ("min critical-point dist. [mm]", 1e3, "max"),
    "min_link_clearance": ("min true link clear. [mm]", 1e3, "max"),
    "link_violations": ("steps link clear. < d0", 1, "min"),
    "max_constraint_violation": ("max violation", 1, "min"),
    "opt_error_max": ("max opt. error", 1, "min"),
    "success_rate": ("success", 1, "max"),
    "fallbacks": ("fallbacks", 1, "min"),
}
TIMING = {
    "solve_us_median": ("solve med. [µs]", 1, "min"),
    "solve_us_p95": ("solve p95 [µs]", 1, "min"),
    "solver_us_median": ("solver's own [µs]", 1, "min"),
    "step_us_median": ("step med. [µs]", 1, "min"),
}


LATEX_PACKAGES = ("booktabs", "graphicx")  # \toprule etc.; \resizebox
# LaTeX for the characters of our cells that are special or not plain ASCII.
_LATEX = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"$<$",
    ">": r"$>$",
    "≤": r"$\leq$",
    "≥": r"$\geq$",
    "µ": r"$\mu$",
    "λ": r"$\lambda$",
    "–": "--",
    "−": "$-$",
}


def latex_escape(text: str) -> str:
    """text as plain LaTeX (no package beyond LATEX_PACKAGES): specials escaped, <, >, µ in math."""
    return "".join(_LATEX.get(c, c) for c in text)


@dataclass(frozen=True)
class Table:
    """A rendered table: a caption, the header, the rows of strings and the bold cells
    (row, column) of the rows."""

    caption: str
    header: list[str]
    rows: list[list[str]]
    bold: set[tuple[int, int]]

    @property
    def label(self) -> str:
        """A LaTeX label from the caption: 'tab:' and its words joined by dashes."""
        words = "".join(c.lower() if c.isalnum() else " " for c in self.caption).split()
        return "tab:" + "-".join(words)

    def markdown(self) -> str:
        cells = [
            [f"**{c}**" if (r, k) in self.bold else c for k, c in enumerate(row)]
            for r, row in enumerate(self.rows)
        ]
        lines = [f"**{self.caption}**", "", "| " + " | ".join(self.header) + " |"]
        lines.append("|" + "|".join("---" for _ in self.header) + "|")
        lines += ["| " + " | ".join(row) + " |" for row in cells]
        return "\n".join(lines) + "\n"

    def latex(self) -> str:
        """A two-column-wide float (table*), scaled to the text width, with a label; needs the
        LaTeX packages LATEX_PACKAGES."""
        esc = latex_escape
        cells = [
            [rf"\textbf{{{esc(c)}}}" if (r, k) in self.bold else esc(c) for k, c in enumerate(row)]
            for r, row in enumerate(self.rows)
        ]
        spec = "l" + "r" * (len(self.header) - 1)
        lines = [
            r"\begin{table*}[t]",
            r"\centering",
            rf"\caption{{{esc(self.caption)}}}",
            rf"\label{{{self.label}}}",
            r"\resizebox{\textwidth}{!}{%",
            rf"\begin{{tabular}}{{{spec}}}",
            r"\toprule",
            " & ".join(esc(h) for h in self.header) + r" \\",
            r"\midrule",
        ]
        lines += [" & ".join(row) + r" \\" for row in cells]
        lines += [r"\bottomrule", r"\end{tabular}}", r"\end{table*}"]
        return "\n".join(lines) + "\n"


def latex_document(tables: list[Table]) -> str:
    """summary.tex: the tables, after a comment naming the packages they need."""
    head = f"% Tables of scara-qp. Needs \\usepackage{{{','.join(LATEX_PACKAGES)}}}.\n"
    return head + "\n".join(t.latex() for t in tables)


def fmt(v: float) -> str:
    """Three significant digits; integers plain; nan as a dash."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if float(v).is_integer() and abs(v) < 1e6:
        return str(int(v))
    return f"{v:.3g}"


def unique_best(values: list[float], sense: str) -> int | None:
    """The index of the best value (sense 'min' or 'max') when exactly one value shows it at
    the digits fmt prints, else None (a tie, or fewer than two values to compare: one
    backend's cells are not best of anything): only that cell is bold."""
    finite = [(k, v) for k, v in enumerate(values) if v is not None and not math.isnan(v)]
    if len(finite) < 2:
        return None
    pick = min if sense == "min" else max
    best = fmt(pick(v for _, v in finite))
    winners = [k for k, v in finite if fmt(v) == best]
    return winners[0] if len(winners) == 1 else None


RANKED = ("solve_us_sgm", "primal_median", "dual_median", "guarded_violation_depth")


def _with_metrics(df: pd.DataFrame) -> pd.DataFrame:
    """df with every metric column the tables read (nan where absent: no run succeeded)."""
    missing = [c for c in [*ACCURACY, *TIMING, *RANKED] if c not in df.columns]
    return df.reindex(columns=[*df.columns, *missing])


def combine(df: pd.DataFrame) -> pd.DataFrame:
    """One line per named (scenario, variant, model, backend, profile), population runs left
    to scara_qp.population: accuracy metrics of repeat 0, timing metrics as the median over the
    timing repeats."""
    keys = ["scenario", "variant", "model", "backend", "profile"]
    df = _with_metrics(df)
    ok = df[(df["error"].fillna("") == "") & (df["population"].fillna("") == "")]
    acc = ok[ok["repeat"] == 0].set_index(keys)[list(ACCURACY)]
    timing = ok[ok["timing_valid"].astype(bool)].groupby(keys)[list(TIMING)].median()
    return acc.join(timing, how="outer").reset_index()


def comparison(df: pd.DataFrame, profile: str = "default") -> list[Table]:
    """Per (scenario, model) in profile: one row per backend, every headline column, best bold."""
    lines = combine(df)
    lines = lines[lines["profile"] == profile]
    columns = ACCURACY | TIMING
    tables = []
    for (scen, variant, model), part in lines.groupby(["scenario", "variant", "model"], sort=False):
        rows, bold = [], set()
        best = {c: unique_best(list(part[c] * columns[c][1]), columns[c][2]) for c in columns}
        for r, (_, line) in enumerate(part.iterrows()):
            row = [line["backend"]]
            for k, (c, (_, scale, _sense)) in enumerate(columns.items(), start=1):
                v = line[c] * scale
                row.append(fmt(v))
                if best[c] == r:
                    bold.add((r, k))
            rows.append(row)
        header = ["backend"] + [label for label, _, _ in columns.values()]
        caption = ", ".join(filter(None, [scen, f"{model} model", f"{profile} settings", variant]))
        tables.append(Table(caption, header, rows, bold))
    return tables


def contestants(rows: pd.DataFrame) -> tuple[list[str], set[str], list[str]]:
    """(ranked backends, the instances they all ran, backends left out). An instance is a
    scenario as run (scenario, variant, model, duration, quick, digest). Ranked: the backends at
    their default options (a spec with options is a parameter study) on the instances all of
    them ran; while none is shared, the one with the fewest instances is left out."""
    instance = _instances(rows)
    sets = {b: set(instance[rows["backend"] == b]) for b in dict.fromkeys(rows["backend"])}
    ranked = [b for b in sets if ":" not in b.removeprefix("qpsolvers:")] or list(sets)
    common = set.intersection(*(sets[b] for b in ranked))
    while not common and len(ranked) > 1:
        ranked.remove(min(ranked, key=lambda b: len(sets[b])))
        common = set.intersection(*(sets[b] for b in ranked))
    return ranked, common, [b for b in sets if b not in ranked]


def _instances(rows: pd.DataFrame) -> pd.Series:
    cols = ["scenario", "variant", "model", "duration", "quick", "digest"]
    return rows[cols].astype(str).agg("|".join, axis=1)


def ranking(df: pd.DataFrame, profile: str) -> Table:
    """qpbenchmark-style ranking over the runs of a profile, every backend on the same runs
    (see contestants; the others are named in the caption). Per backend: the success
    rate (per run, its share of successful steps; a run that raised or was unsafe counts 0),
    the shifted geometric mean of solve time over the timing runs (a failed run counts 10x the
    slowest) and of the per-run median KKT residuals over the accuracy runs (shift: the
    profile's check tolerance), each relative to the best: (v + s) / (best + s), 1 = best."""
    rows_of = _with_metrics(df)[lambda d: d["profile"] == profile]
    ranked, common, left_out = contestants(rows_of)
    rows_of = rows_of[rows_of["backend"].isin(ranked) & _instances(rows_of).isin(common)]
    failed = rows_of["error"].fillna("") != ""
    unsafe = ~(rows_of["guarded_violation_depth"].fillna(np.inf) <= SAFETY_TOL)
    timing = rows_of[rows_of["timing_valid"].astype(bool)]
    acc = rows_of[rows_of["repeat"] == 0]
    # a failed run's time: 10x the slowest measured one; none measured, no time (not 10 us)
    measured = timing["solve_us_sgm"].dropna()
    worst = float(measured.max()) if len(measured) else np.nan
    shift = {"time": SHIFT_US, "primal": CHECK_TOL[profile], "dual": CHECK_TOL[profile]}
    stats = []
    for backend in ranked:
        t = timing[timing["backend"] == backend]
        times = np.where(failed[t.index], 10 * worst, t["solve_us_sgm"]).astype(float)
        a = acc[acc["backend"] == backend]
        zero = failed[a.index] | unsafe[a.index]
        success = np.where(zero, 0.0, a["success_rate"]).astype(float)
        stats.append(
            {
                "backend": backend,
                "success": float(success.mean()) if success.size else math.nan,
                "time": shifted_geomean(times, shift["time"]),
                "primal": shifted_geomean(a["primal_median"].to_numpy(float), shift["primal"]),
                "dual": shifted_geomean(a["dual_median"].to_numpy(float), shift["dual"]),
            }
        )
    best = {k: min((s[k] for s in stats if not math.isnan(s[k])), default=math.nan) for k in shift}
    rows, rels = [], []
    order = sorted(stats, key=lambda s: (-np.nan_to_num(s["success"]), s["time"]))
    for s in order:
        rel = {k: (s[k] + shift[k]) / (best[k] + shift[k]) for k in shift}
        rels.append(rel)
        rows.append(
            [
                s["backend"],
                f"{100 * s['success']:.1f}%",
                fmt(s["time"]),
                fmt(rel["time"]),
                fmt(rel["primal"]),
                fmt(rel["dual"]),
            ]
        )
    bold = set()
    for k, key in ((3, "time"), (4, "primal"), (5, "dual")):
        winner = unique_best([rel[key] for rel in rels], "min")
        if winner is not None:
            bold.add((winner, k))
    header = ["backend", "success", "solve sgm [µs]", "time (rel.)", "primal (rel.)", "dual (rel.)"]
    caption = (
        f"Ranking, {profile} settings, over the {len(common)} instances every ranked backend ran "
        f"(shifted geometric means relative to the best, 1 = best; shifts: {SHIFT_US:g} us for "
        f"time, {CHECK_TOL[profile]:g} for residuals; success: share of steps solved to "
        f"{CHECK_TOL[profile]:g} without fallback, a run that raised or went below d0 - "
        f"{1e3 * SAFETY_TOL:g} mm counts 0)"
        + (f"; not ranked (option variants, fewer runs): {', '.join(left_out)}" if left_out else "")
    )
    return Table(caption, header, rows, bold)

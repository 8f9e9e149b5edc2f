"""Tables for a paper: bold marks the one better value of each column; summary.tex compiles."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from scara_qp.study.report import (
    ACCURACY,
    LATEX_PACKAGES,
    TIMING,
    Table,
    combine,
    comparison,
    fmt,
    latex_document,
    latex_escape,
    ranking,
)

# Per metric a better and a worse value, by the metric's sense (min or max is better).
BETTER = {
    "tracking_rms": (0.001, 0.002),
    "tracking_final_max": (0.0005, 0.003),
    "min_point_distance": (0.031, 0.029),
    "min_link_clearance": (0.030, 0.027),
    "link_violations": (0, 12),
    "max_constraint_violation": (1e-12, 3e-6),
    "opt_error_max": (1e-14, 2e-3),
    "success_rate": (1.0, 0.9),
    "fallbacks": (0, 2),
    "solve_us_median": (6.4, 35.0),
    "solve_us_p95": (7.0, 40.0),
    "solver_us_median": (0.4, 5.0),
    "step_us_median": (15.0, 48.0),
    "solve_us_sgm": (6.5, 36.0),
    "primal_median": (1e-12, 1e-5),
    "dual_median": (1e-11, 1e-4),
}


def runs(good: str = "good", bad: str = "bad", tie: str | None = None) -> pd.DataFrame:
    """Two backends, `bad` listed first, each with an accuracy run (repeat 0) and a timing run
    (repeat 1); `good` better in every metric except `tie`, where both are equal."""
    rows = []
    for name, pick in ((bad, 1), (good, 0)):
        for repeat in (0, 1):
            row = {"scenario": "s", "model": "points", "backend": name, "profile": "default"}
            row |= {"repeat": repeat, "error": "", "timing_valid": repeat == 1}
            # one named scenario as run, safe (the fields that tell runs and instances apart)
            row |= {"variant": "", "population": "", "duration": 10.0, "quick": False}
            row |= {"digest": "d", "guarded_violation_depth": 0.0}
            row |= {k: v[0] if k == tie else v[pick] for k, v in BETTER.items()}
            rows.append(row)
    return pd.DataFrame(rows)


def test_metric_senses_are_covered() -> None:
    assert set(ACCURACY) | set(TIMING) <= set(BETTER)
    for key, (label, _, sense) in (ACCURACY | TIMING).items():
        good, bad = BETTER[key]
        assert (good < bad) == (sense == "min"), label


def test_bold_marks_the_better_backend_in_every_column() -> None:
    (table,) = comparison(runs())
    assert [r[0] for r in table.rows] == ["bad", "good"]
    assert table.bold == {(1, k) for k in range(1, len(table.header))}
    (swapped,) = comparison(runs(good="bad", bad="good"))  # the better one now named "bad"
    assert [r[0] for r in swapped.rows] == ["bad", "good"]
    assert swapped.bold == {(0, k) for k in range(1, len(table.header))}


def test_a_tie_is_not_bold() -> None:
    (table,) = comparison(runs(tie="tracking_rms"))
    column = table.header.index(ACCURACY["tracking_rms"][0])
    assert not any(k == column for _, k in table.bold)
    assert (1, column + 1) in table.bold


def test_ranking_bolds_the_unique_best() -> None:
    table = ranking(runs(), "default")
    assert [r[0] for r in table.rows] == ["good", "bad"]
    assert table.bold == {(0, 3), (0, 4), (0, 5)}
    assert table.rows[0][3] == "1"


def test_latex_structure() -> None:
    (table,) = comparison(runs())
    tex = table.latex()
    assert tex.startswith("\\begin{table*}") and tex.rstrip().endswith("\\end{table*}")
    assert "\\label{tab:s-points-model-default-settings}" in tex
    assert "\\resizebox{\\textwidth}{!}{%" in tex
    body = tex.split("\\midrule")[1].split("\\bottomrule")[0].strip().splitlines()
    assert len(body) == 2
    assert all(line.count(" & ") == len(table.header) - 1 for line in body)
    assert body[1].count("\\textbf{") == len(table.header) - 1 and "\\textbf" not in body[0]
    assert "[$\\mu$s]" in tex and "us]" not in tex.replace("$\\mu$s]", "")
    assert latex_escape("c < d0 & 5% of a_b #1") == r"c $<$ d0 \& 5\% of a\_b \#1"


def _document(tables: list[Table]) -> str:
    return (
        "\\documentclass{article}\n"
        f"\\usepackage{{{','.join(LATEX_PACKAGES)}}}\n"
        "\\begin{document}\n" + latex_document(tables) + "\\end{document}\n"
    )


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex not installed")
def test_summary_tex_compiles(tmp_path: Path) -> None:
    df = runs()
    tables = comparison(df) + [ranking(df, "default")]
    (tmp_path / "doc.tex").write_text(_document(tables))
    done = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "doc.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout[-3000:]
    log = (tmp_path / "doc.log").read_text(errors="replace")
    assert "Missing character" not in log and "Undefined control sequence" not in log
    assert (tmp_path / "doc.pdf").stat().st_size > 0


def test_one_backend_has_no_bold_cell() -> None:
    """Bold marks the one better value of a column; with one backend there is nothing to be
    better than (every cell was bold)."""
    one = runs()[lambda d: d["backend"] == "good"]
    assert [t.bold for t in comparison(one)] == [set()]
    assert ranking(one, "default").bold == set()


def test_a_backend_that_never_ran_a_step_has_no_time_and_no_bold() -> None:
    """Every run of `bad` raised (no step, no metric): ranked alone it has no time (it was
    given 10 x a made-up 1 us, relative time 1, in bold); beside `good` it gets 10 x good's."""
    df = runs()
    bad = df["backend"] == "bad"
    df.loc[bad, list(BETTER)] = float("nan")
    df.loc[bad, "error"] = "BackendError: rnn: k0 dt = 1e+06 would take ..."
    alone = ranking(df[bad], "default")
    assert alone.rows == [["bad", "0.0%", "-", "-", "-", "-"]] and alone.bold == set()
    both = {r[0]: r for r in ranking(df, "default").rows}
    assert both["bad"][2] == fmt(10 * BETTER["solve_us_sgm"][0])


def test_timing_columns_are_the_median_over_timing_repeats_accuracy_from_repeat_0() -> None:
    """good's timing repeats take 1, 2 and 9 us (median 2, mean 4); its accuracy run (repeat
    0) has tracking 1 mm while a timing repeat says 5 mm: the table shows 2 us and 1 mm."""
    df = runs()
    good = df[(df["backend"] == "good") & (df["repeat"] == 1)]
    timed = [good.assign(repeat=r, solve_us_median=v, tracking_rms=5e-3) for r, v in
             ((1, 1.0), (2, 2.0), (3, 9.0))]  # fmt: skip
    df = pd.concat([df[~df.index.isin(good.index)], *timed], ignore_index=True)
    line = combine(df).set_index("backend").loc["good"]
    assert line["solve_us_median"] == 2.0 and line["tracking_rms"] == BETTER["tracking_rms"][0]

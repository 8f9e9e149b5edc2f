"""The shipped qpbenchmark test set: qpbenchmark's own harness runs on an exported sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("qpbenchmark")
pytest.importorskip("pyarrow")

from qpbenchmark.results import Results  # noqa: E402
from qpbenchmark.run import run  # noqa: E402

from scara_qp.study.qpbench import ScaraQP, ranking_markdown, sequence_file  # noqa: E402


def test_qpbenchmark_runs_on_a_sequence(tmp_path: Path) -> None:
    """0.3 s of paper-encounter without culling, every 20th step: every kept problem has rows,
    and qpbenchmark's harness solves each with DAQP and quadprog to the same point."""
    path = sequence_file(tmp_path, [("paper-encounter", 20)], ["duration=0.3", "safety.cull=false"])
    frame = pd.read_parquet(path)
    assert len(frame) > 2 and all(h is not None and h.size for h in frame["h"])
    test_set = ScaraQP(path)
    results = Results(tmp_path / "r.csv", test_set)
    for solver in ("daqp", "quadprog"):
        run(test_set, results, only_settings="default", only_solver=solver)
    df = results.df
    assert len(df) == 2 * len(frame) and df["found"].all()
    assert (df["primal_residual"] < 1e-8).all()
    table = ranking_markdown(results, None)
    assert table.count("| 100.0% |") == 2 and "| daqp |" in table and "| quadprog |" in table
    # the same problems, solved through qpsolvers, agree across the two solvers
    probs = list(test_set)
    import qpsolvers

    for p in probs:
        a = qpsolvers.solve_problem(p, solver="daqp").x
        b = qpsolvers.solve_problem(p, solver="quadprog").x
        np.testing.assert_allclose(a, b, atol=1e-7)

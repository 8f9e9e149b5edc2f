"""scara-qp's closed-loop QP sequences as a qpbenchmark test set, and a run of qpbenchmark's own
harness on them (`python -m scara_qp.qpbench --out results/qpbenchmark`).

Needs the `qpbenchmark` extra (`pip install 'scara-qp[qpbenchmark]'`). The sequences are those
`scara-qp dump-qps --format parquet` writes (under DAQP, the default backend), keeping the steps
that have at least one barrier row and of those every STRIDE-th, so that qpbenchmark's cold,
one-call-per-problem harness runs in about a minute on two cores.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ..core.errors import ScaraQPError

try:
    from qpbenchmark.parquet_test_set import ParquetTestSet
    from qpbenchmark.report import Report
    from qpbenchmark.results import Results
    from qpbenchmark.run import run
except ImportError as e:
    raise ScaraQPError(
        f"scara_qp.qpbench needs the qpbenchmark extra ({e}): pip install 'scara-qp[qpbenchmark]'"
    ) from None

from ..backends import make_backend
from ..model.scenario import load
from ..simulation.outputs import atomic_write, parquet_frame, qp_arrays
from ..simulation.simulate import simulate

# (scenario, stride): every stride-th step that has rows. paper-encounter: 10 s of 1 ms steps,
# N = 3; grid-16: 5 s, N = 16 (32 variables).
SEQUENCES = (("paper-encounter", 50), ("grid-16", 50))
QPBENCHMARK_SHIFT = 10.0  # [s] the runtime shift qpbenchmark's report uses (it requires >= 1)
SECTION = "## Against qpbenchmark"


class ScaraQP(ParquetTestSet):
    """qpbenchmark test set: the QPs of one Parquet file written by dump-qps (or sequence_file)."""

    sparse_only = False

    @property
    def title(self) -> str:
        return "scara-qp closed-loop collision-avoidance QPs"

    @property
    def description(self) -> str:
        return (
            "Velocity-level collision-avoidance QPs of planar 2-link SCARA arms, taken from closed "
            "loops of scara-qp (paper-encounter, N = 3, and grid-16, N = 16) under DAQP: "
            f"the steps with at least one barrier row, every {SEQUENCES[0][1]}-th. Each QP is "
            "solved cold and in isolation; see scara-qp's results for the same QPs in one loop."
        )


def sequence_file(
    out: Path, sequences: Sequence[tuple[str, int]] = SEQUENCES, overrides: Sequence[str] = ()
) -> Path:
    """Simulate each (scenario, stride) under DAQP (with the scenario overrides) and write the
    kept steps of all of them into one Parquet file out/sequences.parquet (qpbenchmark's
    ParquetTestSet layout)."""
    frames = []
    for name, stride in sequences:
        sc = load(name, list(overrides))
        data = qp_arrays(simulate(sc, make_backend("daqp"), keep_qps=True))
        rows = np.flatnonzero(np.diff(data["row_offsets"]) > 0)[::stride]
        frames.append(parquet_frame(data, sc).iloc[rows])
    path = out / "sequences.parquet"
    out.mkdir(parents=True, exist_ok=True)
    pd.concat(frames, ignore_index=True).to_parquet(path, index=False)
    return path


def ranking_markdown(results: Results, ours: pd.DataFrame | None) -> str:
    """qpbenchmark's default-settings success rate and runtime shifted geometric mean (relative
    to the best), next to scara-qp's own ranking rows (success, time rel.) where given."""
    test_set = results.test_set
    tols = test_set.tolerances
    success = results.build_success_rate_df(
        *({s: getattr(t, key) for s, t in tols.items()} for key in ("primal", "dual", "gap"))
    )
    limits = {s: t.runtime for s, t in tols.items()}
    # qpbenchmark's own aggregation, as in its report: already relative to the best
    rel = results.build_shgeom_df("runtime", QPBENCHMARK_SHIFT, limits)["default"]
    lines = [
        "| solver | qpbenchmark success | qpbenchmark time (rel.) | scara-qp success | "
        "scara-qp time (rel.) |",
        "|---|---|---|---|---|",
    ]
    for solver in rel.sort_values().index:
        row = ours.loc[solver] if ours is not None and solver in ours.index else None
        cells = [f"{success.loc[solver, 'default']:.1f}%", f"{rel[solver]:.3g}"]
        cells += [row["success"], row["time (rel.)"]] if row is not None else ["-", "-"]
        lines.append(f"| {solver} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def our_ranking(results_dir: Path) -> pd.DataFrame | None:
    """scara-qp's default-settings ranking table of results_dir/summary.csv, by backend."""
    path = results_dir / "summary.csv"
    if not path.exists():
        return None
    from .harness import read_results
    from .report import ranking

    table = ranking(read_results(path), "default")
    return pd.DataFrame(table.rows, columns=table.header).set_index("backend")


def readme_section(results: Results, ours: pd.DataFrame | None, n: int, seconds: float) -> str:
    """The results README's section on qpbenchmark: what each ranking measures, side by side."""
    kept = ", ".join(f"{name} every {stride}th" for name, stride in SEQUENCES)
    return f"""{SECTION}

[`qpbenchmark/`](qpbenchmark/scara_qp.md) holds the report of qpbenchmark's own harness
(`python -m scara_qp.qpbench`, {seconds:.0f} s with the simulations) on {n} of our QPs,
[`qpbenchmark/sequences.parquet`](qpbenchmark/sequences.parquet): of the closed loops under
DAQP, the steps with at least one barrier row, of those
{kept}. qpbenchmark solves each QP once, cold, in isolation, through
`qpsolvers.solve_problem` (wrapper time included), and counts a solve as a success by its own
tolerances (its default settings: residuals under 1). Our
ranking above measures something else: the same solvers inside one closed loop over every run
of the sweep at default settings, warm workspaces kept from step to step, timing repeats, and
success only when the KKT residuals pass our profile's check and no fallback was needed. A
solver can rank differently in the two: cold set-up cost counts fully in qpbenchmark and mostly
vanishes with a warm workspace. Both rankings' times move between runs on a shared machine.

Default settings; times are shifted geometric means relative to the best (1 = best).

{ranking_markdown(results, ours)}
"""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m scara_qp.qpbench", description=__doc__)
    p.add_argument("--out", default="results/qpbenchmark", help="report folder")
    p.add_argument(
        "--readme",
        help="a results README.md to which the qpbenchmark section is appended (or replaced)",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    start = time.perf_counter()
    test_set = ScaraQP(sequence_file(out))
    results = Results(out / "scara_qp.csv", test_set)
    run(test_set, results, rerun=True)
    Report("scara-qp", results).write(str(out / "scara_qp.md"))
    seconds = time.perf_counter() - start
    n = test_set.count_problems()
    if args.readme:
        readme = Path(args.readme)
        ours = our_ranking(readme.parent)
        text = readme.read_text() if readme.exists() else ""
        text = text.split(SECTION)[0].rstrip("\n") + "\n\n"
        atomic_write(readme, text + readme_section(results, ours, n, seconds))
    print(f"qpbenchmark: {n} QPs in {seconds:.0f} s -> {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

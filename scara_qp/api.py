"""The Python API: run one scenario with one backend, run a sweep (bench), get pandas tables.

    import scara_qp
    result = scara_qp.run("paper-encounter", backend="daqp", overrides=["duration=2"])
    result.trace      # DataFrame, one row per robot per step (trace.csv)
    result.steps      # DataFrame, one row per step (steps.csv)
    result.summary    # dict of headline metrics
    result.save("out/run")
    fig = scara_qp.plots.paper_panels(result.record)

Figures: every function of scara_qp.plots returns a matplotlib Figure; scara_qp.plots.save
writes it as PNG, PDF or SVG.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .backends import Backend, make_backend
from .model.scenario import Scenario, apply_overrides, load, validate
from .simulation.metrics import summarize
from .simulation.outputs import steps_csv, trace_csv, write_run
from .simulation.simulate import Trace, simulate


@dataclass(frozen=True)
class Result:
    """One closed-loop run: `record` the simulator's Trace (arrays, what plots take), `trace`
    and `steps` its tables, `summary` its headline metrics (scara_qp.metrics.summarize)."""

    record: Trace
    trace: pd.DataFrame
    steps: pd.DataFrame
    summary: dict[str, Any]

    def __repr__(self) -> str:
        sc, m = self.record.scenario, self.summary
        return (
            f"Result({sc.name} [{sc.model}], {self.record.backend}: {self.record.n_steps} steps, "
            f"tracking_rms {m['tracking_rms']:.3g} m, min_link_clearance "
            f"{m['min_link_clearance']:.3g} m, fallbacks {m['fallbacks']})"
        )

    def save(self, out: str | Path) -> Path:
        """Write trace.csv, steps.csv and summary.json into the folder out; returns it."""
        out = Path(out)
        write_run(self.record, out)
        return out


def _scenario(spec: str | Scenario, overrides: list[str] | None, model: str | None) -> Scenario:
    """A Scenario from a name or path (scenario.load) or a Scenario, overridden the same way."""
    if not isinstance(spec, Scenario):
        return load(spec, overrides, model)
    raw = apply_overrides(spec.raw, list(overrides or []))
    if model is not None:
        raw = apply_overrides(raw, [f'safety.model="{model}"'])
    return validate(raw, spec.name)


def run(
    scenario: str | Scenario,
    backend: str | Backend = "daqp",
    model: str | None = None,
    overrides: list[str] | None = None,
    reference: bool = False,
) -> Result:
    """Simulate a scenario (a preset name, a TOML path, line-N / grid-N, or a Scenario) with a
    backend (a spec such as "rnn:k0=1e3", or a Backend). overrides: `--set`-style fields
    ("duration=2", "safety.d0=0.05"); model: points, closest or capsules; reference: also solve
    each QP with the high-accuracy reference (the optimality error)."""
    sc = _scenario(scenario, overrides, model)
    solver = make_backend(backend) if isinstance(backend, str) else backend
    record = simulate(sc, solver, reference=reference)
    return Result(
        record=record,
        trace=pd.read_csv(io.StringIO(trace_csv(record))),
        steps=pd.read_csv(io.StringIO(steps_csv(record)), keep_default_na=False, na_values=["nan"]),
        summary=summarize(record),
    )


def bench(
    sweep_file: str | Path | None, out: str | Path, quick: bool = False, **options: Any
) -> pd.DataFrame:
    """Run a sweep file (None: the packaged default) into the folder out (summary.csv, resumed
    if there) and return its table, one row per run: harness.run_sweep on sweep.read_sweep
    (quick: as `bench --quick`), options (workers, scheduler, ...) passed to run_sweep. The
    population statistics of the table: scara_qp.population.statistics(per_run(table))."""
    from .study.harness import run_sweep
    from .study.sweep import read_sweep

    sweep = read_sweep(None if sweep_file is None else str(sweep_file), quick=quick)
    return run_sweep(sweep, Path(out), **options)

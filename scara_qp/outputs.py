"""Files of a run: trace.csv, steps.csv, summary.json, and the QP sequence (.npz). All atomic."""

from __future__ import annotations

import io
import json
import os
import tempfile
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import per_robot_tracking, summarize
from .scenario import validate
from .simulate import FALLBACKS, Trace

PACKAGES = (
    "scara-qp",
    "numpy",
    "scipy",
    "qpsolvers",
    "osqp",
    "clarabel",
    "proxsuite",
    "daqp",
    "piqp",
    "quadprog",
    "numba",
)
TRACE_COLUMNS = "step,t,robot,q1,q2,dq1,dq2,x,y,x_ref,y_ref"
STEP_COLUMNS = (
    "step,t,build_us,solve_us,step_us,status,iterations,min_point_distance,"
    "min_link_clearance,max_constraint_violation,active_constraints,max_multiplier,fallback"
)


def versions() -> dict[str, str | None]:
    """Installed version of each package the numbers depend on (None where not installed)."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


_UMASK = os.umask(0)
os.umask(_UMASK)
_FILE_MODE = 0o666 & ~_UMASK


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write data to path through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(fd, _FILE_MODE)  # mkstemp makes 0600; results are meant to be shared
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _csv(header: str, columns: list[np.ndarray], formats: list[str]) -> str:
    buf = io.StringIO()
    table = np.empty((columns[0].shape[0], len(columns)), dtype=object)
    for k, c in enumerate(columns):
        table[:, k] = c
    np.savetxt(buf, table, fmt=formats, delimiter=",", header=header, comments="")
    return buf.getvalue()


def trace_csv(trace: Trace) -> str:
    """One row per robot per step; exact float repr, so equal runs give equal bytes."""
    S, N = trace.n_steps, trace.scenario.n_robots
    step = np.repeat(np.arange(S), N)
    cols = [
        step,
        trace.t[step],
        np.tile(np.arange(N), S),
        trace.q[..., 0].ravel(),
        trace.q[..., 1].ravel(),
        trace.dq[:, 0::2].ravel(),
        trace.dq[:, 1::2].ravel(),
        trace.ee[..., 0].ravel(),
        trace.ee[..., 1].ravel(),
        trace.ref[..., 0].ravel(),
        trace.ref[..., 1].ravel(),
    ]
    return _csv(TRACE_COLUMNS, cols, ["%d", "%.17g", "%d"] + ["%.17g"] * 8)


def steps_csv(trace: Trace) -> str:
    """One row per step: timings [us], status, distances [m], violation, activity, fallback."""
    cols = [
        np.arange(trace.n_steps),
        trace.t,
        trace.build_ns / 1e3,
        trace.solve_ns / 1e3,
        trace.step_ns / 1e3,
        trace.status,
        trace.iterations,
        trace.min_point_distance,
        trace.min_link_clearance,
        trace.max_violation,
        trace.active,
        trace.max_multiplier,
        np.array(FALLBACKS, dtype=object)[trace.fallback],
    ]
    fmt = (
        ["%d", "%.17g", "%.3f", "%.3f", "%.3f", "%s", "%d"] + ["%.17g"] * 3 + ["%d", "%.17g", "%s"]
    )
    return _csv(STEP_COLUMNS, cols, fmt)


def summary(trace: Trace) -> dict[str, Any]:
    """summary.json's content: scenario, backend, versions, headline metrics."""
    return {
        "scenario": trace.scenario.raw,
        "backend": trace.backend,
        "model": trace.scenario.model,
        "versions": versions(),
        "metrics": summarize(trace),
        "per_robot": per_robot_tracking(trace),
    }


def plain(obj: Any) -> Any:
    """obj with numpy values made Python and non-finite floats made None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | np.ndarray):
        return [plain(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _json(obj: Any) -> str:
    return json.dumps(plain(obj), indent=2, allow_nan=False)


def write_run(trace: Trace, out: Path) -> dict[str, Any]:
    """Write trace.csv, steps.csv and summary.json into out; returns the summary."""
    data = summary(trace)
    atomic_write(out / "trace.csv", trace_csv(trace))
    atomic_write(out / "steps.csv", steps_csv(trace))
    atomic_write(out / "summary.json", _json(data) + "\n")
    return data


def write_qps(trace: Trace, path: Path) -> None:
    """The closed-loop QP sequence as .npz: t (S,), q (S, N, 2), x (S, 2N), and H, f, G, h,
    lb, ub indexed by step (object arrays where the row count varies), scenario (TOML text)."""
    qps = trace.qps

    def stack(get) -> np.ndarray:
        arrays = [get(qp) for qp in qps]
        if len({a.shape for a in arrays}) == 1:
            return np.stack(arrays)
        out = np.empty(len(arrays), dtype=object)
        out[:] = arrays
        return out

    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        t=trace.t,
        q=trace.q,
        x=trace.dq,
        H=stack(lambda p: p.H),
        f=stack(lambda p: p.f),
        G=stack(lambda p: p.G),
        h=stack(lambda p: p.h),
        lb=stack(lambda p: p.lb),
        ub=stack(lambda p: p.ub),
        scenario=np.array(trace.scenario.to_toml()),
    )
    atomic_write(path, buf.getvalue())


def save_trace(trace: Trace, path: Path) -> None:
    """The arrays the figures need (float32), for redrawing without re-simulating."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        t=trace.t,
        q=trace.q.astype(np.float32),
        ee=trace.ee.astype(np.float32),
        ref=trace.ref.astype(np.float32),
        solve_us=(trace.solve_ns / 1e3).astype(np.float32),
        min_point_distance=trace.min_point_distance,
        min_link_clearance=trace.min_link_clearance,
        max_multiplier=trace.max_multiplier.astype(np.float32),
        scenario=trace.scenario.to_toml(),
        backend=trace.backend,
    )
    atomic_write(path, buf.getvalue())


def load_trace(path: Path) -> Trace:
    """A Trace rebuilt from save_trace's file: the plotted fields; the others are nan."""
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    sc = validate(tomllib.loads(str(data["scenario"])), str(path))
    S = data["t"].shape[0]
    nan = np.full(S, np.nan)
    zeros = np.zeros(S, dtype=np.int64)
    return Trace(
        scenario=sc,
        backend=str(data["backend"]),
        t=data["t"],
        q=data["q"].astype(float),
        dq=np.full((S, 2 * sc.n_robots), np.nan),
        ee=data["ee"].astype(float),
        ref=data["ref"].astype(float),
        build_ns=zeros,
        solve_ns=(data["solve_us"] * 1e3).astype(np.int64),
        step_ns=zeros,
        solver_time=nan,
        status=np.full(S, "", dtype=object),
        fallback=zeros,
        iterations=zeros,
        rows=zeros,
        active=zeros,
        min_point_distance=data["min_point_distance"],
        min_link_clearance=data["min_link_clearance"],
        max_violation=nan,
        max_multiplier=data["max_multiplier"].astype(float),
        primal=nan,
        dual=nan,
        gap=nan,
        opt_error=nan,
    )

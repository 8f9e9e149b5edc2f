"""scara-qp: the collision-avoidance QP of N planar SCARA arms, solved by the paper's recurrent
neural network and by off-the-shelf QP solvers inside one closed loop.

The Python API (README, "Python API"): `run` one scenario with one backend and get a `Result`
(pandas tables, summary, save), `bench` a sweep file into a DataFrame (as `scara-qp bench`),
draw figures with `plots` (each function returns a matplotlib Figure), export QP sequences
with `write_qps`. Those that need pandas or matplotlib load on first use.
"""

from importlib import import_module
from typing import Any

from .backends import Backend, make_backend
from .core import BackendError, ConfigError, ScaraQPError, __version__
from .model import QP, Builder, Scenario, build_qp, load
from .simulation import Trace, simulate, summarize

# The names that need pandas or matplotlib, loaded on first use: name -> its module.
_LAZY = {
    "Result": "api",
    "bench": "api",
    "plots": "study.plots",
    "qp_arrays": "simulation.outputs",
    "read_sweep": "study.sweep",
    "run": "api",
    "run_sweep": "study.harness",
    "write_qps": "simulation.outputs",
}
__all__ = [
    "QP",
    "Backend",
    "BackendError",
    "Builder",
    "ConfigError",
    "ScaraQPError",
    "Scenario",
    "Trace",
    "__version__",
    "build_qp",
    "load",
    "make_backend",
    "simulate",
    "summarize",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'scara_qp' has no attribute {name!r}")
    module = import_module(f".{_LAZY[name]}", __name__)
    value = module if _LAZY[name].rpartition(".")[2] == name else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])

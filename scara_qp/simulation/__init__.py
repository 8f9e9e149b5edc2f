"""The simulation layer: the closed loop (one QP a step, explicit Euler), its Trace, the metrics
of a run and the files a run writes. Imports model, backends and core."""

from .metrics import summarize
from .simulate import Trace, simulate

__all__ = ["Trace", "simulate", "summarize"]

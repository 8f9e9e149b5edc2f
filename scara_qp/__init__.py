"""scara-qp: the collision-avoidance QP of N planar SCARA arms, solved by the paper's recurrent
neural network and by off-the-shelf QP solvers inside one closed loop."""

from .errors import BackendError, ConfigError, ScaraQPError
from .problem import QP, Builder, build_qp
from .scenario import Scenario, load

__version__ = "0.1.0"
__all__ = [
    "QP",
    "BackendError",
    "Builder",
    "ConfigError",
    "ScaraQPError",
    "Scenario",
    "build_qp",
    "load",
]

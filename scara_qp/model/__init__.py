"""The model layer: kinematics of N planar 2-link SCARAs, trajectories, scenarios (TOML, presets,
generated families) and the one builder that emits each step's QP. Imports only core."""

from . import cluster, generate  # noqa: F401  (register line-N, grid-N, random-N, cluster-N)
from .families import FAMILIES, Family, register_family
from .kinematics import Arms, Pose
from .problem import QP, Builder, build_qp
from .scenario import Scenario, load

__all__ = [
    "FAMILIES",
    "QP",
    "Arms",
    "Builder",
    "Family",
    "Pose",
    "Scenario",
    "build_qp",
    "load",
    "register_family",
]

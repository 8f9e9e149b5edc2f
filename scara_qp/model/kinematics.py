"""Forward and inverse kinematics of N planar 2-link SCARA arms, vectorised over robots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.jit import njit


@njit
def _forward(bases, links, q, P, J):
    """Fill P (N, 3, 2) and J (N, 3, 2, 2) for joint angles q (N, 2); see Arms.forward."""
    for i in range(bases.shape[0]):
        l1, l2 = links[i, 0], links[i, 1]
        c1, s1 = np.cos(q[i, 0]), np.sin(q[i, 0])
        c12, s12 = np.cos(q[i, 0] + q[i, 1]), np.sin(q[i, 0] + q[i, 1])
        P[i, 0, 0], P[i, 0, 1] = bases[i, 0], bases[i, 1]
        P[i, 1, 0], P[i, 1, 1] = bases[i, 0] + l1 * c1, bases[i, 1] + l1 * s1
        P[i, 2, 0], P[i, 2, 1] = P[i, 1, 0] + l2 * c12, P[i, 1, 1] + l2 * s12
        J[i, 1, 0, 0], J[i, 1, 1, 0] = -l1 * s1, l1 * c1
        J[i, 2, 0, 0], J[i, 2, 1, 0] = -l1 * s1 - l2 * s12, l1 * c1 + l2 * c12
        J[i, 2, 0, 1], J[i, 2, 1, 1] = -l2 * s12, l2 * c12


@dataclass(frozen=True, slots=True)
class Pose:
    """Critical points and their Jacobians for N robots.

    points: (N, 3, 2) [m] base p0, elbow p1, end effector p2.
    jac: (N, 3, 2, 2) [m/rad] d p_k / d q_i, indexed [robot, point, xy, joint].
    """

    points: np.ndarray
    jac: np.ndarray

    @property
    def end_effector(self) -> np.ndarray:
        """(N, 2) [m]."""
        return self.points[:, 2]


@dataclass(frozen=True)
class Arms:
    """Geometry of N SCARA arms: bases (N, 2) [m] and link lengths (N, 2) [m]."""

    bases: np.ndarray
    links: np.ndarray

    @property
    def n(self) -> int:
        return self.bases.shape[0]

    @property
    def reach(self) -> np.ndarray:
        """(N,) [m] outer radius l1 + l2 of each workspace annulus."""
        return self.links.sum(axis=1)

    @property
    def inner_reach(self) -> np.ndarray:
        """(N,) [m] inner radius |l1 - l2| of each workspace annulus."""
        return np.abs(self.links[:, 0] - self.links[:, 1])

    def forward(self, q: np.ndarray) -> Pose:
        """Critical points and Jacobians at joint angles q (N, 2) [rad]: p0 = b, p1 = b + l1 u(q1),
        p2 = p1 + l2 u(q1 + q2), u(a) = (cos a, sin a); J_0 = 0, J_1 = [l1 u'(q1), 0],
        J_2 = [l1 u'(q1) + l2 u'(q1 + q2), l2 u'(q1 + q2)]."""
        n = self.n
        P, J = np.empty((n, 3, 2)), np.zeros((n, 3, 2, 2))
        _forward(self.bases, self.links, np.ascontiguousarray(q, dtype=float), P, J)
        return Pose(points=P, jac=J)

    def inverse(self, targets: np.ndarray, elbow: np.ndarray) -> np.ndarray:
        """Joint angles (N, 2) [rad] that put each end effector at targets (N, 2) [m].

        elbow: (N,) +1 for the branch q2 >= 0, -1 for q2 <= 0. Targets must be reachable.
        """
        l1, l2 = self.links[:, 0], self.links[:, 1]
        d = targets - self.bases
        r2 = np.einsum("ij,ij->i", d, d)
        c2 = np.clip((r2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
        q2 = elbow * np.arccos(c2)
        q1 = np.arctan2(d[:, 1], d[:, 0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        return np.stack([q1, q2], axis=1)

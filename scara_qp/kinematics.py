"""Forward and inverse kinematics of N planar 2-link SCARA arms, vectorised over robots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _u(a: np.ndarray) -> np.ndarray:
    """Unit vectors (cos a, sin a), shape (..., 2)."""
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _du(a: np.ndarray) -> np.ndarray:
    """Derivatives (-sin a, cos a) of _u, shape (..., 2)."""
    return np.stack([-np.sin(a), np.cos(a)], axis=-1)


@dataclass(frozen=True)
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
        """Critical points and Jacobians at joint angles q (N, 2) [rad]."""
        l1, l2 = self.links[:, 0, None], self.links[:, 1, None]
        a1, a12 = q[:, 0], q[:, 0] + q[:, 1]
        u1, u12, du1, du12 = _u(a1), _u(a12), _du(a1), _du(a12)
        p1 = self.bases + l1 * u1
        p2 = p1 + l2 * u12
        n = self.n
        jac = np.zeros((n, 3, 2, 2))
        jac[:, 1, :, 0] = l1 * du1
        jac[:, 2, :, 0] = l1 * du1 + l2 * du12
        jac[:, 2, :, 1] = l2 * du12
        return Pose(points=np.stack([self.bases, p1, p2], axis=1), jac=jac)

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

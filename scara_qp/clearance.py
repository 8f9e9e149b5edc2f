"""Distances between robots: critical-point distance, link clearance, and the static pair sets."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from .geometry import segment_closest
from .kinematics import Arms, Pose

if TYPE_CHECKING:
    from .scenario import Scenario

# The 9 critical-point pairs (a of robot i, b of robot j) and the 4 link pairs of a robot pair.
POINT_PAIRS = np.array([(a, b) for a in range(3) for b in range(3)])
LINK_PAIRS = np.array([(a, b) for a in range(2) for b in range(2)])


def pairs_within(arms: Arms, gap: float | np.ndarray) -> np.ndarray:
    """Robot pairs (P, 2), i < j, whose workspace discs come closer than gap [m] (scalar, or (N,)
    per-robot: the pair uses gap_i + gap_j). A k-d tree on the bases avoids all-against-all."""
    gap = np.broadcast_to(np.asarray(gap, float), (arms.n,))
    radius = arms.reach + gap
    tree = cKDTree(arms.bases)
    pairs = np.array(sorted(tree.query_pairs(r=2 * float(radius.max()))), dtype=int).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    keep = np.linalg.norm(arms.bases[i] - arms.bases[j], axis=1) < radius[i] + radius[j]
    return pairs[keep]


def metric_pairs(arms: Arms) -> np.ndarray:
    """The robot pairs that can hold the minimum distance: a pair whose discs' gap exceeds the
    largest possible distance of the closest-possible pair never does. Static, exact."""
    if arms.n < 2:
        return np.zeros((0, 2), dtype=int)
    i, j = np.triu_indices(arms.n, k=1)
    centre = np.linalg.norm(arms.bases[i] - arms.bases[j], axis=1)
    upper = centre + arms.reach[i] + arms.reach[j]
    lower = centre - arms.reach[i] - arms.reach[j]
    keep = lower <= upper.min()
    return np.stack([i[keep], j[keep]], axis=1)


def point_distances(pose: Pose, pairs: np.ndarray) -> np.ndarray:
    """(P, 9) [m] distances between critical points a of robot i and b of robot j."""
    pa = pose.points[pairs[:, 0]][:, POINT_PAIRS[:, 0]]
    pb = pose.points[pairs[:, 1]][:, POINT_PAIRS[:, 1]]
    return np.linalg.norm(pa - pb, axis=-1)


def link_distances(pose: Pose, pairs: np.ndarray) -> np.ndarray:
    """(P, 4) [m] segment-to-segment distances between link a of robot i and link b of robot j."""
    pi, pj = pose.points[pairs[:, 0]], pose.points[pairs[:, 1]]
    la, lb = LINK_PAIRS[:, 0], LINK_PAIRS[:, 1]
    return segment_closest(pi[:, la], pi[:, la + 1], pj[:, lb], pj[:, lb + 1])[4]


def min_point_distance(pose: Pose, pairs: np.ndarray) -> float:
    """The paper's d_min [m]: minimum over critical-point pairs of different robots."""
    return float(point_distances(pose, pairs).min()) if len(pairs) else np.inf


def min_link_clearance(pose: Pose, pairs: np.ndarray, link_radius: float) -> float:
    """Minimum link-to-link distance minus 2 link_radius [m] (inf if N = 1)."""
    if not len(pairs):
        return np.inf
    return float(link_distances(pose, pairs).min()) - 2.0 * link_radius


def guarded_distance(scenario: Scenario, q: np.ndarray) -> tuple[float, int, int]:
    """The distance the scenario's model guards (link clearance for capsules, else point distance)
    at joint angles q (N, 2), and the robot pair holding it."""
    pairs = metric_pairs(scenario.arms)
    if not len(pairs):
        return np.inf, -1, -1
    pose = scenario.arms.forward(q)
    if scenario.model == "capsules":
        per_pair = link_distances(pose, pairs).min(axis=1) - 2.0 * scenario.link_radius
    else:
        per_pair = point_distances(pose, pairs)[:, 1:].min(axis=1)  # base-base is not guarded
    k = int(np.argmin(per_pair))
    return float(per_pair[k]), int(pairs[k, 0]), int(pairs[k, 1])

"""Distances between robots: critical-point distance, link clearance, and the static pair sets."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..core.jit import njit
from .geometry import closest_params
from .kinematics import Arms, Pose

# The 9 critical-point pairs (a of robot i, b of robot j) and the 4 link pairs of a robot pair.
POINT_PAIRS = np.array([(a, b) for a in range(3) for b in range(3)])
LINK_PAIRS = np.array([(a, b) for a in range(2) for b in range(2)])
# The capsules model's 12 point-to-link rows of a robot pair, as (feature of i, feature of j):
# critical point k is k, link w (from point w to point w + 1) is LINK + w. Each point of i
# against each link of j, then each link of i against each point of j. Two links that do not
# cross are closest at an endpoint of one of them, so these rows hold every link pair's distance.
LINK = 3
CAPSULE_ROWS = np.array(
    [(k, LINK + w) for k in range(3) for w in range(2)]
    + [(LINK + w, k) for w in range(2) for k in range(3)]
)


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
    """The robot pairs that can hold the minimum distance, closest discs first (by pair_gaps): a
    pair whose discs' gap exceeds the largest possible distance of the closest-possible pair
    never does. Static, exact."""
    if arms.n < 2:
        return np.zeros((0, 2), dtype=int)
    i, j = np.triu_indices(arms.n, k=1)
    centre = np.linalg.norm(arms.bases[i] - arms.bases[j], axis=1)
    upper = centre + arms.reach[i] + arms.reach[j]
    lower = centre - arms.reach[i] - arms.reach[j]
    keep = np.flatnonzero(lower <= upper.min())
    keep = keep[np.argsort(lower[keep], kind="stable")]
    return np.stack([i[keep], j[keep]], axis=1)


def pair_gaps(arms: Arms, pairs: np.ndarray) -> np.ndarray:
    """(M,) [m] the smallest distance any point of robot i can have from any point of robot j,
    for the pairs (M, 2): base distance minus both reaches (negative where the discs overlap).
    A lower bound on every critical-point and link distance of the pair, whatever q."""
    i, j = pairs[:, 0], pairs[:, 1]
    return np.linalg.norm(arms.bases[i] - arms.bases[j], axis=1) - arms.reach[i] - arms.reach[j]


@njit
def _point_distance(P, i, a, j, b):
    return np.hypot(P[i, a, 0] - P[j, b, 0], P[i, a, 1] - P[j, b, 1])


@njit
def _link_distance(P, i, a, j, b):
    """Distance between link a of robot i (segment P[i, a] - P[i, a + 1]) and link b of j."""
    s, t = closest_params(
        P[i, a, 0], P[i, a, 1], P[i, a + 1, 0], P[i, a + 1, 1],
        P[j, b, 0], P[j, b, 1], P[j, b + 1, 0], P[j, b + 1, 1],
    )  # fmt: skip
    dx = (1 - s) * P[i, a, 0] + s * P[i, a + 1, 0] - (1 - t) * P[j, b, 0] - t * P[j, b + 1, 0]
    dy = (1 - s) * P[i, a, 1] + s * P[i, a + 1, 1] - (1 - t) * P[j, b, 1] - t * P[j, b + 1, 1]
    return np.hypot(dx, dy)


@njit
def _pair_distances(P, pairs, points, links):
    """Fill points (M, 9) and links (M, 4) [m] for the robot pairs (M, 2) at critical points P."""
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        for k in range(9):
            points[p, k] = _point_distance(P, i, k // 3, j, k % 3)
        for k in range(4):
            links[p, k] = _link_distance(P, i, k // 2, j, k % 2)


@njit
def circles(P, centre, radius):
    """centre (N, 2), radius (N,) [m]: a disc holding each robot's links at its critical points
    P (N, 3, 2) (around the centroid of the three: it holds their triangle)."""
    for i in range(P.shape[0]):
        cx = (P[i, 0, 0] + P[i, 1, 0] + P[i, 2, 0]) / 3.0
        cy = (P[i, 0, 1] + P[i, 1, 1] + P[i, 2, 1]) / 3.0
        r = 0.0
        for k in range(3):
            r = max(r, np.hypot(P[i, k, 0] - cx, P[i, k, 1] - cy))
        centre[i, 0], centre[i, 1], radius[i] = cx, cy, r


@njit
def disc_gap(centre, radius, i, j):
    """A lower bound [m] on every distance between robots i and j: their discs' gap."""
    dx, dy = centre[i, 0] - centre[j, 0], centre[i, 1] - centre[j, 1]
    return np.hypot(dx, dy) - radius[i] - radius[j]


@njit
def _min_distances(P, pairs, gaps):
    """(d_min, minimum link distance) [m] over the pairs (M, 2) at critical points P. pairs are
    sorted by their static gaps (M,) (pair_gaps, or -inf for none known): the scan stops at the
    first pair whose gap is no smaller than both minima found, since no later pair can beat
    them, and skips a pair whose discs at P (circles) are that far apart."""
    dp, dl = np.inf, np.inf
    centre, radius = np.empty((P.shape[0], 2)), np.empty(P.shape[0])
    circles(P, centre, radius)
    for p in range(pairs.shape[0]):
        if gaps[p] >= dp and gaps[p] >= dl:
            break
        i, j = pairs[p, 0], pairs[p, 1]
        near = disc_gap(centre, radius, i, j)
        if near >= dp and near >= dl:
            continue
        for k in range(9):
            dp = min(dp, _point_distance(P, i, k // 3, j, k % 3))
        for k in range(4):
            dl = min(dl, _link_distance(P, i, k // 2, j, k % 2))
    return dp, dl


def pair_distances(pose: Pose, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M, 9) critical-point distances (a of robot i, b of robot j, in POINT_PAIRS order) and
    (M, 4) link-to-link segment distances (LINK_PAIRS order) [m] of the robot pairs (M, 2)."""
    points, links = np.empty((len(pairs), 9)), np.empty((len(pairs), 4))
    _pair_distances(pose.points, pairs, points, links)
    return points, links


def min_distances(
    pose: Pose, pairs: np.ndarray, link_radius: float, gaps: np.ndarray | None = None
) -> tuple[float, float]:
    """The paper's d_min (minimum critical-point distance between robots) and the minimum link
    clearance (segment distance minus 2 link_radius) [m] over the pairs (M, 2); inf for fewer
    than two robots. With gaps (pair_gaps of pairs sorted by them, as metric_pairs gives), the
    scan stops where no later pair can be closer."""
    gaps = np.full(len(pairs), -np.inf) if gaps is None else gaps
    dp, dl = _min_distances(pose.points, pairs, gaps)
    return dp, dl - 2.0 * link_radius


def guarded_distance(
    arms: Arms, q: np.ndarray, model: str, link_radius: float
) -> tuple[float, int, int]:
    """The distance a constraint model guards (link clearance minus 2 link_radius for capsules,
    else point distance) [m] at joint angles q (N, 2) [rad], and the robot pair holding it."""
    pairs = metric_pairs(arms)
    if not len(pairs):
        return np.inf, -1, -1
    points, links = pair_distances(arms.forward(q), pairs)
    if model == "capsules":
        per_pair = links.min(axis=1) - 2.0 * link_radius
    else:
        per_pair = points[:, 1:].min(axis=1)  # base-base is not guarded
    k = int(np.argmin(per_pair))
    return float(per_pair[k]), int(pairs[k, 0]), int(pairs[k, 1])


def links_crossed(arms: Arms, q: np.ndarray) -> np.ndarray:
    """(S,) bool: at joint angles q (S, N, 2) [rad], whether some link of one robot intersects
    (crosses or touches: true segment distance 0) a link of another. Only robot pairs whose
    workspace discs overlap can; per step and link pair, the sign test of 2-D orientations
    (collinear segments cross where their extents overlap)."""
    pairs = pairs_within(arms, 0.0)
    S = q.shape[0]
    if not len(pairs):
        return np.zeros(S, dtype=bool)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    l1, l2 = arms.links[:, 0], arms.links[:, 1]
    elbow = arms.bases + l1[:, None] * np.stack([np.cos(q1), np.sin(q1)], axis=-1)
    tip = elbow + l2[:, None] * np.stack([np.cos(q12), np.sin(q12)], axis=-1)
    ends = np.stack([np.broadcast_to(arms.bases, elbow.shape), elbow, tip], axis=2)  # (S,N,3,2)
    i, j = pairs[:, 0], pairs[:, 1]
    a, b = LINK_PAIRS[:, 0], LINK_PAIRS[:, 1]
    p, p2 = ends[:, i][:, :, a], ends[:, i][:, :, a + 1]  # (S, P, 4, 2)
    r, r2 = ends[:, j][:, :, b], ends[:, j][:, :, b + 1]
    o1, o2 = _orient(p, p2, r), _orient(p, p2, r2)
    o3, o4 = _orient(r, r2, p), _orient(r, r2, p2)
    straddle = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    collinear = (o1 == 0) & (o2 == 0)
    overlap = (np.minimum(p, p2) <= np.maximum(r, r2)) & (np.minimum(r, r2) <= np.maximum(p, p2))
    overlap = overlap.all(axis=-1)
    return (straddle & (~collinear | overlap)).any(axis=(1, 2))


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The sign of the turn a -> b -> c (cross product of b - a and c - a), elementwise."""
    u, v = b - a, c - a
    return np.sign(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0])

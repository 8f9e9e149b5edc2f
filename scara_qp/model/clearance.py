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
    (collinear segments cross where their extents overlap), compiled (_crossed)."""
    pairs = pairs_within(arms, 0.0)
    S = q.shape[0]
    out = np.zeros(S, dtype=np.bool_)
    if not len(pairs):
        return out
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    l1, l2 = arms.links[:, 0], arms.links[:, 1]
    elbow = arms.bases + l1[:, None] * np.stack([np.cos(q1), np.sin(q1)], axis=-1)
    tip = elbow + l2[:, None] * np.stack([np.cos(q12), np.sin(q12)], axis=-1)
    ends = np.stack([np.broadcast_to(arms.bases, elbow.shape), elbow, tip], axis=2)  # (S,N,3,2)
    _crossed(ends, pairs, out)
    return out


@njit
def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """The sign of the turn a -> b -> c (cross product of b - a and c - a): 1, -1, 0 (nan for
    nan input, as np.sign)."""
    cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if cross > 0.0:
        return 1.0
    if cross < 0.0:
        return -1.0
    return 0.0 if cross == 0.0 else np.nan


@njit
def _overlap(p: np.ndarray, p2: np.ndarray, r: np.ndarray, r2: np.ndarray) -> bool:
    """Whether the bounding boxes of segments [p, p2] and [r, r2] overlap (touching counts)."""
    for k in range(2):
        if min(p[k], p2[k]) > max(r[k], r2[k]) or min(r[k], r2[k]) > max(p[k], p2[k]):
            return False
    return True


@njit
def _crossed(ends: np.ndarray, pairs: np.ndarray, out: np.ndarray) -> None:
    """out[s] = whether at step s a link of robot pairs[k, 0] meets one of pairs[k, 1]; ends
    (S, N, 3, 2) base, elbow, tip [m]. Link a runs from ends[.., a] to ends[.., a + 1]."""
    for s in range(ends.shape[0]):
        for k in range(pairs.shape[0]):
            e, f = ends[s, pairs[k, 0]], ends[s, pairs[k, 1]]
            for a in range(2):
                for b in range(2):
                    p, p2, r, r2 = e[a], e[a + 1], f[b], f[b + 1]
                    o1, o2 = _orient(p, p2, r), _orient(p, p2, r2)
                    o3, o4 = _orient(r, r2, p), _orient(r, r2, p2)
                    if not (o1 * o2 <= 0.0 and o3 * o4 <= 0.0):
                        continue
                    if o1 != 0.0 or o2 != 0.0 or _overlap(p, p2, r, r2):
                        out[s] = True
                        break
                if out[s]:
                    break
            if out[s]:
                break

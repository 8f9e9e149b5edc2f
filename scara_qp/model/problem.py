"""The velocity-level QP of one control step, built for all robots and constraint rows at once.

    minimise 1/2 x^T H x + f^T x   subject to   G x <= h,   lb <= x <= ub

x (2N,) [rad/s] stacks the joint velocities of all robots. Each barrier row touches two robots:
row r reads a_i[r] . x[2 i_r : 2 i_r + 2] + a_j[r] . x[2 j_r : 2 j_r + 2] <= h[r]. See DESIGN.md.
Each row is scaled as the scenario's safety.rows says (_row_scale: the same feasible set and
minimiser under every scaling; docs/design.md, "Conditioning").
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..core.jit import njit
from .clearance import CAPSULE_ROWS, LINK, POINT_PAIRS, circles, disc_gap, pairs_within
from .kinematics import Pose, _forward
from .scenario import MODELS, ROWS, Scenario
from .trajectory import _evaluate


@dataclass(frozen=True)
class QP:
    """One step's QP with row metadata. m barrier rows, n = 2N variables.

    H_blocks (N, 2, 2) the diagonal blocks of H; f (n,); values (m, 4) the nonzeros of each row
    of G (a_i then a_j), in the columns (m, 4) 2 i + (0, 1), 2 j + (0, 1) of the two robots it
    touches; index (5, m) per row: robot_i, robot_j, feature_i, feature_j (each robot's critical
    point k as k; for capsules one side is a link w, as clearance.LINK + w: a point of one robot
    against a link of the other) and row_id, the row's index into `candidates`, stable across
    steps (each also a property); h (m,); lb, ub (n,);
    candidates (R, 2) the robot pair of every candidate row: every feature pair of the robot
    pairs the broad phase keeps (all pairs when culling is off). Static: the sparsity pattern of
    the largest G, for backends that keep a fixed-pattern workspace. Culled rows are absent, and
    so are capsule rows that repeat another of their pair (see _seen).
    """

    H_blocks: np.ndarray
    f: np.ndarray
    values: np.ndarray
    columns: np.ndarray
    index: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    candidates: np.ndarray

    @property
    def robot_i(self) -> np.ndarray:
        """(m,) the first robot of each row."""
        return self.index[0]

    @property
    def robot_j(self) -> np.ndarray:
        """(m,) the second robot of each row."""
        return self.index[1]

    @property
    def feature_i(self) -> np.ndarray:
        """(m,) robot_i's critical point k (as k) or, for capsules, link w (as LINK + w)."""
        return self.index[2]

    @property
    def feature_j(self) -> np.ndarray:
        """(m,) robot_j's critical point or link of each row (coded as feature_i)."""
        return self.index[3]

    @property
    def row_id(self) -> np.ndarray:
        """(m,) each row's index into `candidates`, stable across steps."""
        return self.index[4]

    @property
    def n(self) -> int:
        return self.f.shape[0]

    @property
    def m(self) -> int:
        return self.h.shape[0]

    @property
    def n_candidates(self) -> int:
        return self.candidates.shape[0]

    @property
    def a_i(self) -> np.ndarray:
        """(m, 2) the coefficients of robot_i's joint velocities in each row."""
        return self.values[:, :2]

    @property
    def a_j(self) -> np.ndarray:
        """(m, 2) the coefficients of robot_j's joint velocities in each row."""
        return self.values[:, 2:]

    @cached_property
    def groups(self) -> np.ndarray:
        """(N,) each robot's group: the connected components of the graph whose edges are this
        step's rows (robot_i, robot_j), numbered 0, 1, ... in the order of their first robot.
        Robots of different groups share no row (H is block diagonal), so the QP separates
        exactly into one QP per group."""
        label = np.empty(self.n // 2, dtype=np.int64)
        components(self.robot_i, self.robot_j, label)
        return label

    @cached_property
    def H(self) -> np.ndarray:
        """Dense H (n, n)."""
        H = np.zeros((self.n, self.n))
        _scatter_blocks(self.H_blocks, H)
        return H

    @cached_property
    def G(self) -> np.ndarray:
        """Dense G (m, n)."""
        G = np.zeros((self.m, self.n))
        _scatter_rows(self.columns, self.values, G)
        return G

    @cached_property
    def H_sparse(self) -> sp.csc_matrix:
        """H as CSC, built from the blocks (4 nonzeros per robot, no dense intermediate)."""
        n = self.n
        rows = (2 * np.arange(n // 2)[:, None, None] + np.arange(2)[None, :, None]).repeat(2, 2)
        # column-major within each block: data[c, r] = H[r, c]
        data = self.H_blocks.transpose(0, 2, 1).reshape(-1)
        indices = rows.transpose(0, 2, 1).reshape(-1)
        return sp.csc_matrix((data, indices, 2 * np.arange(n + 1)), shape=(n, n))

    @cached_property
    def G_sparse(self) -> sp.csr_matrix:
        """G as CSR, built from the row pieces (4 nonzeros per row, no dense intermediate)."""
        m = self.m
        return sp.csr_matrix(
            (self.values.reshape(-1), self.columns.reshape(-1), 4 * np.arange(m + 1)),
            shape=(m, self.n),
        )

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ (self.H @ x) + self.f @ x)


class Builder:
    """Builds the QP of each step for one scenario. The candidate rows (which robot pairs, which
    features) are fixed at construction from the static bases; `build` only evaluates them."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        arms = scenario.arms
        n = arms.n
        self.model = scenario.model
        self.clearance = scenario.d0 + (2 * scenario.link_radius if self.model == "capsules" else 0)
        qmax = scenario.qdot_max.reshape(n, 2)
        # Largest speed [m/s per m of |d|] any point of robot i can have in the box: column bounds
        # of the end-effector Jacobian (l1 + l2 for joint 1, l2 for joint 2) dominate all others,
        # and a point of a link moves with a convex combination of its ends' Jacobians.
        self._speed = qmax[:, 0] * arms.reach + qmax[:, 1] * arms.links[:, 1]
        if scenario.cull:
            pairs = pairs_within(arms, self._cull_gap())
        else:
            pairs = np.stack(np.triu_indices(n, k=1), axis=1)
        self.pairs = pairs
        # per pair: the robots' distance from which the whole pair is culled (tested each step
        # on the discs around their links, before any row is evaluated)
        self._reach = self._never_binds(self._speed[pairs[:, 0]] + self._speed[pairs[:, 1]])
        self._box, self._lb = scenario.qdot_max, -scenario.qdot_max
        self._qmax = qmax
        tr = scenario.trajectories
        self._table = np.concatenate(
            [
                arms.bases,
                arms.links,
                tr.center,
                tr.radius[:, None],
                tr.omega[:, None],
                tr.phase[:, None],
                tr.sweep,
                tr.line_period[:, None],
                qmax,
                1 / arms.links**2,
            ],
            axis=1,
        )
        self._feat = self._row_set()
        per = 1 if self.model == "closest" else len(self._feat)
        self.candidates = np.repeat(pairs, per, axis=0)
        self.n_candidates = R = self.candidates.shape[0]
        self._N = n
        sc = scenario
        # kernel model code (points 0, closest 1, capsules 2), C0, eps, D, k1, cull, row scaling
        # code (ROWS order): one array (each argument of a compiled call costs dispatch time)
        code = MODELS.index(self.model)
        consts = (code, sc.feedback_gain, sc.regularization, self.clearance, sc.gain, sc.cull)
        consts += (ROWS.index(sc.rows),)
        self._params = np.array(consts, dtype=float)
        self._rows_f, self._rows_i = np.empty((R, 5)), np.empty((R, 9), dtype=np.int64)
        self._kernel = _assemble  # the compiled call of assemble (bench's baselines swap it)

    def _row_set(self) -> np.ndarray:
        """(K, 2) the (feature_i, feature_j) of a robot pair's candidate rows (closest: the
        critical-point pairs it picks one from); constant base-base rows are left out."""
        return CAPSULE_ROWS if self.model == "capsules" else POINT_PAIRS[1:]

    def _cull_gap(self) -> np.ndarray:
        """Per-robot share of the distance beyond which every row of a pair is provably
        inactive: each robot gets half of never_binds(2 s_i); that is enough for every pair,
        gap_i + gap_j >= never_binds(s_i + s_j), because the bound is convex in the speed."""
        return 0.5 * self._never_binds(2 * self._speed)

    def _never_binds(self, c: np.ndarray) -> np.ndarray:
        """The distance [m] from which no row of a pair with speed bound c = s_i + s_j binds.

        A row with |d| >= delta has k1 h >= k1 (delta^2 - D^2) / 2 and box-maximal left side
        <= c delta; it never binds once delta >= (c + sqrt(c^2 + k1^2 D^2)) / k1."""
        k1, D = self.scenario.gain, self.clearance
        return (c + np.sqrt(c**2 + (k1 * D) ** 2)) / k1

    def assemble(self, q: np.ndarray, t: float) -> tuple[QP, Pose]:
        """The QP at joint angles q (N, 2) [rad] and time t [s], and the pose it was built at.
        One compiled call evaluates kinematics, r_d(t), the objective and every candidate row."""
        F, ints, m = self._kernel(
            self._params, self._table, self.pairs, self._reach, self._feat,
            np.ascontiguousarray(q, float), float(t), self._rows_f, self._rows_i,
        )  # fmt: skip
        N, e = self._N, 24 * self._N  # e: where the rows start in F
        fields = {
            "H_blocks": F[18 * N : 22 * N].reshape(N, 2, 2),
            "f": F[22 * N : e],
            "values": F[e : e + 4 * m].reshape(m, 4),
            "columns": ints[: 4 * m].reshape(m, 4),
            "index": ints[4 * m :].reshape(5, m),
            "h": F[e + 4 * m :],
            "lb": self._lb,
            "ub": self._box,
            "candidates": self.candidates,
        }
        # The frozen dataclass's __init__ sets each field through object.__setattr__ (about 1 us
        # for the 9, a fifteenth of a step at N = 3); filling __dict__ makes the same object.
        qp = object.__new__(QP)
        qp.__dict__.update(fields)
        pose = Pose(points=F[: 6 * N].reshape(N, 3, 2), jac=F[6 * N : 18 * N].reshape(N, 3, 2, 2))
        return qp, pose

    def build(self, q: np.ndarray, t: float) -> QP:
        """The QP at joint angles q (N, 2) [rad] and time t [s]."""
        return self.assemble(q, t)[0]


# Builder._table has one row per robot, the constants the kernel needs in one array (each array
# argument of a compiled call costs dispatch time): columns base 0:2, links 2:4, center 4:6,
# radius 6, omega 7, phase 8, sweep 9:11, line period 11, qdot_max 12:14, 1 / link length^2
# 14:16. (Literal slices in
# the kernel: numba reloads slice objects held in globals on every call.) Each array a compiled
# call returns costs about 0.4 us to box, so the kernel returns two: F = points (6N), Jacobians
# (12N), H blocks (4N), f (2N), row values (4m), h (m); ints = columns (4m), then the index
# (5, m); assemble views them. Rows are evaluated into the
# Builder's kept (R, 5) / (R, 9) buffers first, since m is known only at the end.


@njit
def _assemble(params, table, pairs, reach, feat, q, t, rows_f, rows_i):
    P, J, H, f, limits, out = _setup(params, table, reach, q, t, rows_f, rows_i)
    m = _scaled_rows(params, P, J, H, pairs, feat, limits, out, rows_f, rows_i)
    return _pack(P, J, H, f, rows_f, rows_i, m)


@njit
def _scaled_rows(params, P, J, H, pairs, feat, limits, out, rows_f, rows_i):
    """The step's rows (_rows) in the scale params[6] asks for (_scale_rows); returns m. What
    _assemble and the compiled loop both call, so that neither leaves out the scaling."""
    m = _rows(int(params[0]), P, J, pairs, feat, limits, out)
    if params[6] != 0:
        _scale_rows(int(params[6]), H, rows_f, rows_i, m)
    return m


@njit
def _setup(params, table, reach, q, t, rows_f, rows_i):
    """Kinematics, r_d(t), the objective and the link discs; the limits and row outputs the
    row kernels take (see _emit)."""
    C0, eps, D, k1, cull = params[1], params[2], params[3], params[4], params[5]
    n = table.shape[0]
    P, J = np.empty((n, 3, 2)), np.zeros((n, 3, 2, 2))
    _forward(table[:, 0:2], table[:, 2:4], q, P, J)
    r_d, rdot_d, ts = np.empty((1, n, 2)), np.empty((1, n, 2)), np.empty((1, n))
    ts[:] = t
    _evaluate(
        table[:, 4:6],
        table[:, 6],
        table[:, 7],
        table[:, 8],
        table[:, 9:11],
        table[:, 11],
        ts,
        r_d,
        rdot_d,
    )
    H, f = np.empty((n, 2, 2)), np.empty(2 * n)
    _objective(P, J, r_d[0], rdot_d[0], C0, eps, H, f)
    vals, h, cols = rows_f[:, :4], rows_f[:, 4], rows_i[:, :4]
    meta = rows_i[:, 4:].T  # robot_i, robot_j, feature_i, feature_j, row_id
    centre, radius = np.empty((n, 2)), np.empty(n)
    circles(P, centre, radius)
    limits = (D, k1, table[:, 12:14], cull, reach, centre, radius, table[:, 14:16])
    return P, J, H, f, limits, (vals, cols, h, meta)


@njit
def _pack(P, J, H, f, rows_f, rows_i, m):
    """The two arrays assemble returns (layout above) from the first m rows of the buffers."""
    n = P.shape[0]
    vals, h, cols, meta = rows_f[:, :4], rows_f[:, 4], rows_i[:, :4], rows_i[:, 4:].T
    e = 24 * n
    F, ints = np.empty(e + 5 * m), np.empty(9 * m, dtype=np.int64)
    F[: 6 * n], F[6 * n : 18 * n] = P.ravel(), J.ravel()
    F[18 * n : 22 * n], F[22 * n : e] = H.ravel(), f
    F[e : e + 4 * m], F[e + 4 * m :] = vals[:m].ravel(), h[:m]
    ints[: 4 * m] = cols[:m].ravel()
    ints[4 * m :] = meta[:, :m].ravel()
    return F, ints, m


@njit
def components(robot_i, robot_j, label):
    """Fill label (N,) with the connected component of each robot in the graph whose edges are
    the rows (robot_i[r], robot_j[r]), numbered in the order of their first robot (union-find
    with path halving); returns the number of components."""
    N = label.shape[0]
    parent = np.arange(N)
    for r in range(robot_i.shape[0]):
        a, b = robot_i[r], robot_j[r]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a != b:
            parent[max(a, b)] = min(a, b)
    count = 0
    for i in range(N):
        root = i
        while parent[root] != root:
            root = parent[root]
        if root == i:
            label[i] = count
            count += 1
        else:
            label[i] = label[root]
    return count


@njit
def _scatter_blocks(Hb, H):
    for i in range(Hb.shape[0]):
        for a in range(2):
            for b in range(2):
                H[2 * i + a, 2 * i + b] = Hb[i, a, b]


@njit
def _scatter_rows(cols, vals, G):
    for r in range(cols.shape[0]):
        for c in range(4):
            G[r, cols[r, c]] = vals[r, c]


@njit
def _objective(P, J, r_d, rdot_d, C0, eps, H, f):
    for i in range(P.shape[0]):
        v0 = rdot_d[i, 0] - C0 * (P[i, 2, 0] - r_d[i, 0])
        v1 = rdot_d[i, 1] - C0 * (P[i, 2, 1] - r_d[i, 1])
        for a in range(2):
            f[2 * i + a] = -(J[i, 2, 0, a] * v0 + J[i, 2, 1, a] * v1)
            for b in range(2):
                H[i, a, b] = J[i, 2, 0, a] * J[i, 2, 0, b] + J[i, 2, 1, a] * J[i, 2, 1, b]
            H[i, a, a] += eps


@njit
def _dJ(J, r, u, v, w, d0, d1, c):
    """d^T J_c[:, c] for the point (1 - w) p_u + w p_v of robot r (w held fixed): its Jacobian
    is the same blend of J[r, u] and J[r, v] (u = v, w = 0 for a critical point)."""
    x = (1 - w) * J[r, u, 0, c] + w * J[r, v, 0, c]
    y = (1 - w) * J[r, u, 1, c] + w * J[r, v, 1, c]
    return d0 * x + d1 * y


@njit
def _emit(d0, d1, J, i, ui, vi, s, j, uj, vj, t, fa, fb, rid, far, limits, out, m):
    """Write row m (a_i = -d^T J_a, a_j = d^T J_b, h = k1 (|d|^2 - D^2) / 2) unless culled:
    a row whose box-maximal left side is <= h never binds; one with |d| >= far (the pair's
    reach) is culled before its coefficients are computed, as it would fail that test too.
    d = a - b [m], a the point at s between critical points ui and vi of robot i, b the one at t
    between uj and vj of robot j (see _dJ), in the paper's scale (_scale_rows rescales the
    emitted rows; culling tests are scale-free). limits = (D, k1, qmax, cull, ...); out = (vals,
    cols, h, meta). Returns the next free row."""
    D, k1, qmax, cull = limits[0], limits[1], limits[2], limits[3]
    if cull and d0 * d0 + d1 * d1 >= far * far:
        return m
    vals, cols, h, meta = out
    ai0, ai1 = -_dJ(J, i, ui, vi, s, d0, d1, 0), -_dJ(J, i, ui, vi, s, d0, d1, 1)
    aj0, aj1 = _dJ(J, j, uj, vj, t, d0, d1, 0), _dJ(J, j, uj, vj, t, d0, d1, 1)
    hr = 0.5 * k1 * (d0 * d0 + d1 * d1 - D * D)
    top = abs(ai0) * qmax[i, 0] + abs(ai1) * qmax[i, 1] + abs(aj0) * qmax[j, 0]
    top += abs(aj1) * qmax[j, 1]
    if cull and hr >= top:
        return m
    vals[m, 0], vals[m, 1], vals[m, 2], vals[m, 3], h[m] = ai0, ai1, aj0, aj1, hr
    cols[m, 0], cols[m, 1], cols[m, 2], cols[m, 3] = 2 * i, 2 * i + 1, 2 * j, 2 * j + 1
    meta[0, m], meta[1, m], meta[2, m], meta[3, m], meta[4, m] = i, j, fa, fb, rid
    return m + 1


@njit
def _scale_rows(scaling, H, rows_f, rows_i, m):
    """Multiply each of the first m rows (values and h) by its _row_scale factor, bit for bit
    what scaling inside _emit gives. A pass of its own because that was measured: with the factor
    in _emit (H in its limits), a grid-64 build with the paper's rows took about 5x longer."""
    for r in range(m):
        v = rows_f[r]
        w = _row_scale(scaling, H, rows_i[r, 4], rows_i[r, 5], v[0], v[1], v[2], v[3])
        for c in range(5):
            v[c] *= w


@njit
def _row_scale(scaling, H, i, j, ai0, ai1, aj0, aj1):
    """The positive factor a row (a_i, a_j, h) is multiplied by (same feasible set, same
    minimiser; only the multipliers' scale changes): 1 for the paper's rows (scaling 0), 1 / |g|
    for unit rows (1), 1 / sqrt(g H^-1 g^T) for sigma rows (2), g = (a_i, a_j) the row's
    gradient. A row whose gradient vanishes (|d| = 0 or d orthogonal to both Jacobians) stays
    as it is."""
    if scaling == 0:
        return 1.0
    if scaling == 1:
        size = ai0 * ai0 + ai1 * ai1 + aj0 * aj0 + aj1 * aj1
    else:
        size = _inverse_form(H, i, ai0, ai1) + _inverse_form(H, j, aj0, aj1)
    return 1.0 / np.sqrt(size) if size > 0.0 else 1.0


@njit
def _inverse_form(H, i, a0, a1):
    """a H_i^-1 a^T for robot i's 2 x 2 block H_i (positive definite: regularization > 0, or
    J^T J of a non-singular arm; a singular block gives 0, leaving the row unscaled)."""
    p, q, r = H[i, 0, 0], H[i, 0, 1], H[i, 1, 1]
    det = p * r - q * q
    if det <= 0.0:
        return 0.0
    return (r * a0 * a0 - 2.0 * q * a0 * a1 + p * a1 * a1) / det


@njit
def _to_link(P, inv, r, w, x, y):
    """(t, dx, dy): (x, y) [m] minus the point of link w of robot r closest to it, and that
    point's parameter t along the link (held fixed for the row's Jacobian: exact where the point
    is interior, by the envelope theorem; the end's own Jacobian where it is clamped). inv
    (N, 2) [1/m^2] the inverse squared link lengths (links have positive length)."""
    ax, ay = P[r, w, 0], P[r, w, 1]
    ux, uy = P[r, w + 1, 0] - ax, P[r, w + 1, 1] - ay
    t = min(max(((x - ax) * ux + (y - ay) * uy) * inv[r, w], 0.0), 1.0)
    return t, x - ax - t * ux, y - ay - t * uy


@njit
def _seen(seen, k):
    """(seen with bit k set, whether it was set). A capsule row whose link end is clamped is the
    point-point row of two critical points, which up to four rows of a robot pair repeat (the
    points at a shared elbow, say): _rows keeps the first, and base-base (constant) never."""
    bit = 1 << k
    return seen | bit, (seen & bit) != 0


@njit
def _rows(code, P, J, pairs, feat, limits, out):
    """Evaluate every candidate row (code 0 points, 1 closest, 2 capsules); returns m. With
    culling, a pair whose link discs are at least reach[p] apart is skipped whole: each of its
    rows has |d| >= that and would be culled by its own test (see Builder._never_binds)."""
    m, K, lim = 0, feat.shape[0], limits
    cull, reach, centre, radius, inv = limits[3], limits[4], limits[5], limits[6], limits[7]
    for p in range(pairs.shape[0]):
        i, j, far = pairs[p, 0], pairs[p, 1], reach[p]
        if cull and disc_gap(centre, radius, i, j) >= far:
            continue
        if code == 2:  # capsules: d = (point of i) - (closest point of j's link), or reversed
            seen = 1  # bit 3 a + b: a row of critical points a of i, b of j (bit 0: base-base)
            for k in range(K):
                a, b, rid = feat[k, 0], feat[k, 1], K * p + k
                if a < LINK:  # critical point a of robot i against link w of robot j
                    w = b - LINK
                    t, d0, d1 = _to_link(P, inv, j, w, P[i, a, 0], P[i, a, 1])
                    if t == 0.0 or t == 1.0:  # the point-point row (a, w + t)
                        seen, repeat = _seen(seen, 3 * a + w + int(t))
                        if repeat:
                            continue
                    m = _emit(d0, d1, J, i, a, a, 0.0, j, w, w + 1, t, a, b, rid, far, lim,
                              out, m)  # fmt: skip
                else:  # link w of robot i against critical point b of robot j
                    w = a - LINK
                    s, d0, d1 = _to_link(P, inv, i, w, P[j, b, 0], P[j, b, 1])
                    if s == 0.0 or s == 1.0:  # the point-point row (w + s, b)
                        seen, repeat = _seen(seen, 3 * (w + int(s)) + b)
                        if repeat:
                            continue
                    m = _emit(-d0, -d1, J, i, w, w + 1, s, j, b, b, 0.0, a, b, rid, far, lim,
                              out, m)  # fmt: skip
            continue
        best, kb = np.inf, 0
        for k in range(K):
            a, b = feat[k, 0], feat[k, 1]
            d0, d1 = P[i, a, 0] - P[j, b, 0], P[i, a, 1] - P[j, b, 1]
            if code == 0:  # points: every critical-point pair
                m = _emit(d0, d1, J, i, a, a, 0.0, j, b, b, 0.0, a, b, K * p + k, far, lim,
                          out, m)  # fmt: skip
            elif d0 * d0 + d1 * d1 < best:  # closest: remember the nearest pair
                best, kb = d0 * d0 + d1 * d1, k
        if code == 1:
            a, b = feat[kb, 0], feat[kb, 1]
            d0, d1 = P[i, a, 0] - P[j, b, 0], P[i, a, 1] - P[j, b, 1]
            m = _emit(d0, d1, J, i, a, a, 0.0, j, b, b, 0.0, a, b, p, far, lim, out, m)
    return m


def build_qp(scenario: Scenario, q: np.ndarray, t: float) -> QP:
    """One-off QP at joint angles q (N, 2) [rad] and time t [s] (see Builder for repeated use)."""
    return Builder(scenario).build(q, t)

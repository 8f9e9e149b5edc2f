"""The velocity-level QP of one control step, built for all robots and constraint rows at once.

    minimise 1/2 x^T H x + f^T x   subject to   G x <= h,   lb <= x <= ub

x (2N,) [rad/s] stacks the joint velocities of all robots. Each barrier row touches two robots:
row r reads a_i[r] . x[2 i_r : 2 i_r + 2] + a_j[r] . x[2 j_r : 2 j_r + 2] <= h[r]. See DESIGN.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .clearance import LINK_PAIRS, POINT_PAIRS, pairs_within
from .geometry import segment_closest
from .kinematics import Pose
from .scenario import Scenario

ROWS_PER_PAIR = {"points": 8, "closest": 1, "capsules": 4}


@dataclass(frozen=True)
class QP:
    """One step's QP with row metadata. m barrier rows, n = 2N variables.

    H_blocks (N, 2, 2) the diagonal blocks of H; f (n,); a_i, a_j (m, 2) the two nonzero pieces
    of each row of G; robot_i, robot_j (m,) the robots they touch; feature_i, feature_j (m,) the
    critical point (points, closest) or link (capsules) of each robot; h (m,); lb, ub (n,);
    row_id (m,) the row's index among the candidate rows of the unculled QP, stable across steps;
    candidates (R, 2) the robot pair of every candidate row (static: the sparsity pattern of the
    unculled G, for backends that keep a fixed-pattern workspace).
    """

    H_blocks: np.ndarray
    f: np.ndarray
    a_i: np.ndarray
    a_j: np.ndarray
    robot_i: np.ndarray
    robot_j: np.ndarray
    feature_i: np.ndarray
    feature_j: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    row_id: np.ndarray
    candidates: np.ndarray

    @property
    def n(self) -> int:
        return self.f.shape[0]

    @property
    def m(self) -> int:
        return self.h.shape[0]

    @property
    def n_candidates(self) -> int:
        return self.candidates.shape[0]

    @cached_property
    def columns(self) -> np.ndarray:
        """(m, 4) the columns of G holding a_i (first two) and a_j (last two)."""
        two = np.arange(2)
        return np.concatenate(
            [2 * self.robot_i[:, None] + two, 2 * self.robot_j[:, None] + two], axis=1
        )

    @cached_property
    def values(self) -> np.ndarray:
        """(m, 4) the nonzeros of G in the order of `columns`."""
        return np.concatenate([self.a_i, self.a_j], axis=1)

    @cached_property
    def H(self) -> np.ndarray:
        """Dense H (n, n)."""
        n = self.n
        H = np.zeros((n // 2, 2, n // 2, 2))
        k = np.arange(n // 2)
        H[k, :, k, :] = self.H_blocks
        return H.reshape(n, n)

    @cached_property
    def G(self) -> np.ndarray:
        """Dense G (m, n)."""
        G = np.zeros((self.m, self.n))
        np.put_along_axis(G, self.columns, self.values, axis=1)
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
        # of the end-effector Jacobian (l1 + l2 for joint 1, l2 for joint 2) dominate all others.
        self._speed = qmax[:, 0] * arms.reach + qmax[:, 1] * arms.links[:, 1]
        if scenario.cull:
            pairs = pairs_within(arms, self._cull_gap())
        else:
            pairs = np.stack(np.triu_indices(n, k=1), axis=1)
        self.pairs = pairs
        self._box = scenario.qdot_max
        self._qmax = qmax
        per = ROWS_PER_PAIR[self.model]
        self.n_candidates = per * len(pairs)
        if self.model == "capsules":
            self._feat = LINK_PAIRS
        else:
            self._feat = POINT_PAIRS[1:]  # base-base rows are constant: dropped
        rep = len(self._feat) if self.model != "closest" else 1
        self._ri = np.repeat(pairs[:, 0], rep)
        self._rj = np.repeat(pairs[:, 1], rep)
        self._row_id = np.arange(self.n_candidates)
        self.candidates = np.stack([self._ri, self._rj], axis=1)

    def _cull_gap(self) -> np.ndarray:
        """Per-robot share of the gap beyond which every row of a pair is provably inactive.

        A row with |d| >= delta has k1 h >= k1 (delta^2 - D^2) / 2 and box-maximal left side
        <= (s_i + s_j) delta; it never binds once delta >= (c + sqrt(c^2 + k1^2 D^2)) / k1 with
        c = s_i + s_j. Split between the two robots in proportion: gap_i from s_i alone is an
        enough: gap_i + gap_j >= delta*(s_i + s_j) because sqrt(c^2 + K^2) is convex in c."""
        k1, D = self.scenario.gain, self.clearance
        c = 2 * self._speed
        return 0.5 * (c + np.sqrt(c**2 + (k1 * D) ** 2)) / k1

    def objective(self, pose: Pose, t: float) -> tuple[np.ndarray, np.ndarray]:
        """H blocks (N, 2, 2) and f (2N,) of the tracking objective at time t."""
        sc = self.scenario
        r_d, rdot_d = sc.trajectories(t)
        J = pose.jac[:, 2]
        rdot_ref = rdot_d - sc.feedback_gain * (pose.end_effector - r_d)
        H = np.einsum("nki,nkj->nij", J, J) + sc.regularization * np.eye(2)
        f = -np.einsum("nki,nk->ni", J, rdot_ref).reshape(-1)
        return H, f

    def features(self, pose: Pose) -> tuple[np.ndarray, ...]:
        """Per candidate row: d (R, 2), J_a (R, 2, 2), J_b (R, 2, 2), feature_i, feature_j (R,)."""
        P, J = pose.points, pose.jac
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        if self.model == "capsules":
            la, lb = LINK_PAIRS[:, 0], LINK_PAIRS[:, 1]
            pi, pj = P[i], P[j]
            s, t, ci, cj, _ = segment_closest(pi[:, la], pi[:, la + 1], pj[:, lb], pj[:, lb + 1])
            s, t = s[..., None, None], t[..., None, None]
            Ja = (1 - s) * J[i][:, la] + s * J[i][:, la + 1]
            Jb = (1 - t) * J[j][:, lb] + t * J[j][:, lb + 1]
            fa, fb = np.broadcast_to(la, s.shape[:2]), np.broadcast_to(lb, s.shape[:2])
            d = ci - cj
        else:
            fa, fb = self._feat[:, 0], self._feat[:, 1]
            d = P[i][:, fa] - P[j][:, fb]  # (P, 8, 2)
            Ja, Jb = J[i][:, fa], J[j][:, fb]
            fa, fb = np.broadcast_to(fa, d.shape[:2]), np.broadcast_to(fb, d.shape[:2])
            if self.model == "closest":
                k = np.argmin(np.einsum("pkx,pkx->pk", d, d), axis=1)
                rows = np.arange(len(k))
                d, Ja, Jb, fa, fb = (a[rows, k][:, None] for a in (d, Ja, Jb, fa, fb))
        flat = (d.reshape(-1, 2), Ja.reshape(-1, 2, 2), Jb.reshape(-1, 2, 2))
        return (*flat, fa.reshape(-1), fb.reshape(-1))

    def build(self, q: np.ndarray, t: float, pose: Pose | None = None) -> QP:
        """The QP at joint angles q (N, 2) [rad] and time t [s]."""
        sc = self.scenario
        pose = self.scenario.arms.forward(q) if pose is None else pose
        H, f = self.objective(pose, t)
        d, Ja, Jb, fa, fb = self.features(pose)
        a_i = -np.einsum("rk,rkl->rl", d, Ja)
        a_j = np.einsum("rk,rkl->rl", d, Jb)
        h = 0.5 * sc.gain * (np.einsum("rk,rk->r", d, d) - self.clearance**2)
        ri, rj, row_id = self._ri, self._rj, self._row_id
        if sc.cull:
            # the largest value the row's left side takes in the box; at or below h it never binds
            top = (np.abs(a_i) * self._qmax[ri]).sum(1) + (np.abs(a_j) * self._qmax[rj]).sum(1)
            keep = h < top
            a_i, a_j, h, fa, fb = a_i[keep], a_j[keep], h[keep], fa[keep], fb[keep]
            ri, rj, row_id = ri[keep], rj[keep], row_id[keep]
        return QP(
            H_blocks=H,
            f=f,
            a_i=a_i,
            a_j=a_j,
            robot_i=ri,
            robot_j=rj,
            feature_i=fa,
            feature_j=fb,
            h=h,
            lb=-self._box,
            ub=self._box,
            row_id=row_id,
            candidates=self.candidates,
        )


def build_qp(scenario: Scenario, q: np.ndarray, t: float) -> QP:
    """One-off QP at joint angles q (N, 2) [rad] and time t [s] (see Builder for repeated use)."""
    return Builder(scenario).build(q, t)

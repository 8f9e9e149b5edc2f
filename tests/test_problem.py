"""The QP builder against an independent loop construction written here from DESIGN.md, finite
differences of the barrier functions, and solutions by a different solver."""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from scara_qp import QP, Builder
from scara_qp.model import scenario

SPECS = ("paper-encounter", "paper-free")
# DESIGN.md, not the module's table (capsules: candidates; repeats of a point pair are absent)
ROWS_PER_PAIR = {"points": 8, "closest": 1, "capsules": 12}
LINK = 3  # a capsule row's link w is coded LINK + w (QP.feature_i); critical point k is k
FD_STEP = 1e-6

# ---------------------------------------------------------------------------------------------
# Independent references (loops over robots, pairs and features; no code of the package)
# ---------------------------------------------------------------------------------------------


def _fk(base, links, q) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Critical points p0, p1, p2 and Jacobians of one robot (DESIGN.md), scalar maths."""
    bx, by = float(base[0]), float(base[1])
    l1, l2 = float(links[0]), float(links[1])
    q1, q2 = float(q[0]), float(q[1])
    p1 = np.array([bx + l1 * math.cos(q1), by + l1 * math.sin(q1)])
    p2 = np.array([p1[0] + l2 * math.cos(q1 + q2), p1[1] + l2 * math.sin(q1 + q2)])
    du1 = np.array([-math.sin(q1), math.cos(q1)])
    du12 = np.array([-math.sin(q1 + q2), math.cos(q1 + q2)])
    J1 = np.zeros((2, 2))
    J1[:, 0] = l1 * du1
    J2 = np.zeros((2, 2))
    J2[:, 0] = l1 * du1 + l2 * du12
    J2[:, 1] = l2 * du12
    return [np.array([bx, by]), p1, p2], [np.zeros((2, 2)), J1, J2]


def _desired(spec: dict, t: float) -> tuple[np.ndarray, np.ndarray]:
    """r_d(t), rdot_d(t) of one robot's trajectory table, from the formulas of the schema."""
    if spec["kind"] == "circle":
        w = (1.0 if spec["direction"] == "ccw" else -1.0) * 2 * math.pi / spec["period"]
        a = spec["phase"] + w * t
        c, rho = spec["center"], spec["radius"]
        r = np.array([c[0] + rho * math.cos(a), c[1] + rho * math.sin(a)])
        return r, np.array([-rho * w * math.sin(a), rho * w * math.cos(a)])
    if spec["kind"] == "line":
        start, end, T = np.array(spec["start"]), np.array(spec["end"]), spec["period"]
        tau = t / T - math.floor(t / T)
        if tau < 0.5:
            return start + 2 * tau * (end - start), 2 * (end - start) / T
        return start + (2 - 2 * tau) * (end - start), -2 * (end - start) / T
    return np.array(spec["point"], dtype=float), np.zeros(2)


class Reference:
    """The scenario's QP built with loops from the validated raw table (sc.raw)."""

    def __init__(self, sc: scenario.Scenario) -> None:
        raw = sc.raw
        self.model = raw["safety"]["model"]
        self.bases = [r["base"] for r in raw["robots"]]
        self.links = [r["links"] for r in raw["robots"]]
        self.specs = [r["trajectory"] for r in raw["robots"]]
        self.n = len(self.bases)
        self.k1 = raw["safety"]["gain"]
        rho = raw["safety"]["link_radius"]
        self.D = raw["safety"]["d0"] + (2 * rho if self.model == "capsules" else 0.0)
        self.C0 = raw["control"]["feedback_gain"]
        self.eps = raw["control"]["regularization"]
        qmax = np.atleast_1d(np.asarray(raw["control"]["qdot_max"], float))
        self.qmax = np.resize(qmax, 2 * self.n) if qmax.size in (1, 2) else qmax

    def fk(self, q: np.ndarray):
        return [_fk(self.bases[i], self.links[i], q[i]) for i in range(self.n)]

    def feature(self, q, i, j, fa, fb, lam=None):
        """d, J_a, J_b of the row (robot i feature fa, robot j feature fb) at q. A capsule row
        is a critical point against a link (coded LINK + w): the link's point closest to the
        critical point, at the link parameter lam (found at q when None), held fixed."""
        (Pi, Ji), (Pj, Jj) = (
            _fk(self.bases[i], self.links[i], q[i]),
            _fk(self.bases[j], self.links[j], q[j]),
        )
        if self.model != "capsules":
            return Pi[fa] - Pj[fb], Ji[fa], Jj[fb]
        if fa < LINK:
            w = fb - LINK
            lam = _point_param(Pi[fa], Pj[w], Pj[w + 1]) if lam is None else lam
            c, Jc = (1 - lam) * Pj[w] + lam * Pj[w + 1], (1 - lam) * Jj[w] + lam * Jj[w + 1]
            return Pi[fa] - c, Ji[fa], Jc
        w = fa - LINK
        lam = _point_param(Pj[fb], Pi[w], Pi[w + 1]) if lam is None else lam
        c, Jc = (1 - lam) * Pi[w] + lam * Pi[w + 1], (1 - lam) * Ji[w] + lam * Ji[w + 1]
        return c - Pj[fb], Jc, Jj[fb]

    def link_param(self, q, i, j, fa, fb) -> float:
        """The link parameter of capsule row (i, j, fa, fb) at q."""
        (Pi, _), (Pj, _) = (
            _fk(self.bases[i], self.links[i], q[i]),
            _fk(self.bases[j], self.links[j], q[j]),
        )
        if fa < LINK:
            return _point_param(Pi[fa], Pj[fb - LINK], Pj[fb - LINK + 1])
        return _point_param(Pj[fb], Pi[fa - LINK], Pi[fa - LINK + 1])

    def capsule_rows(self, q, i, j) -> list[tuple[int, int, int, int]]:
        """Each critical point against each link, both ways, less repeats: a row whose link end
        is clamped is a point-point row; the first of those per point pair is kept, base-base
        (constant) never."""
        keys = [(i, j, k, LINK + w) for k in range(3) for w in range(2)]
        keys += [(i, j, LINK + w, k) for w in range(2) for k in range(3)]
        seen, out = {(0, 0)}, []
        for key in keys:
            lam = self.link_param(q, *key)
            if lam in (0.0, 1.0):
                fa, fb = key[2:]
                ends = (fa, fb - LINK + int(lam)) if fa < LINK else (fa - LINK + int(lam), fb)
                if ends in seen:
                    continue
                seen.add(ends)
            out.append(key)
        return out

    def barrier(self, q, i, j, fa, fb, lam=None) -> float:
        d = self.feature(q, i, j, fa, fb, lam)[0]
        return 0.5 * (float(d @ d) - self.D**2)

    def rows(self, q) -> list[tuple[int, int, int, int]]:
        """(i, j, feature_i, feature_j) of every row, cull off."""
        out = []
        for i in range(self.n):
            for j in range(i + 1, self.n):
                if self.model == "capsules":  # each point against each link, both ways
                    out += self.capsule_rows(q, i, j)
                    continue
                feats = [(a, b) for a in range(3) for b in range(3) if (a, b) != (0, 0)]
                if self.model == "points":
                    out += [(i, j, a, b) for a, b in feats]
                else:
                    dist = [np.linalg.norm(self.feature(q, i, j, a, b)[0]) for a, b in feats]
                    a, b = feats[int(np.argmin(dist))]
                    out.append((i, j, a, b))
        return out

    def qp(self, q: np.ndarray, t: float):
        """Dense H, f, G, h, lb, ub and the row keys."""
        n2 = 2 * self.n
        H = self.eps * np.eye(n2)
        f = np.zeros(n2)
        poses = self.fk(q)
        for i in range(self.n):
            pts, jacs = poses[i]
            r_d, rdot_d = _desired(self.specs[i], t)
            rdot_ref = rdot_d - self.C0 * (pts[2] - r_d)
            H[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] += jacs[2].T @ jacs[2]
            f[2 * i : 2 * i + 2] = -jacs[2].T @ rdot_ref
        keys = self.rows(q)
        G = np.zeros((len(keys), n2))
        h = np.zeros(len(keys))
        for r, (i, j, a, b) in enumerate(keys):
            d, Ja, Jb = self.feature(q, i, j, a, b)
            G[r, 2 * i : 2 * i + 2] = -d @ Ja
            G[r, 2 * j : 2 * j + 2] = d @ Jb
            h[r] = self.k1 * 0.5 * (float(d @ d) - self.D**2)
        return H, f, G, h, -self.qmax, self.qmax, keys


def _point_param(p, a, b) -> float:
    """The parameter of the point of segment [a, b] closest to p (a scalar projection)."""
    u = b - a
    return min(1.0, max(0.0, float((p - a) @ u) / float(u @ u)))


def _keys(qp: QP) -> list[tuple[int, int, int, int]]:
    return [
        (int(a), int(b), int(c), int(d))
        for a, b, c, d in zip(qp.robot_i, qp.robot_j, qp.feature_i, qp.feature_j, strict=True)
    ]


def _solve_daqp(qp: QP) -> np.ndarray:
    G, h = (qp.G, qp.h) if qp.m else (None, None)
    x = qpsolvers.solve_qp(
        qp.H, qp.f, G=G, h=h, lb=qp.lb, ub=qp.ub, solver="daqp", primal_tol=1e-12, dual_tol=1e-12
    )
    assert x is not None
    return x


def _solve_quadprog(H, f, G, h, lb, ub) -> np.ndarray:
    G, h = (G, h) if len(h) else (None, None)
    x = qpsolvers.solve_qp(H, f, G=G, h=h, lb=lb, ub=ub, solver="quadprog")
    assert x is not None
    return x


def _box_top(G: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """max over lb <= x <= ub of each row's left side G_r x, by a loop."""
    top = np.zeros(G.shape[0])
    for r in range(G.shape[0]):
        top[r] = sum(max(G[r, k] * lb[k], G[r, k] * ub[k]) for k in range(G.shape[1]))
    return top


def _load(spec: str, model: str, gain: float | None = None, cull: bool = False, extra=()):
    over = [f"safety.cull={str(cull).lower()}", *extra]
    if gain is not None:
        over.append(f"safety.gain={gain}")
    return scenario.load(spec, over, model=model)


def _states(sc, rng, count, spread=0.8, feasible=True):
    """Random (q, t) near q0; with feasible, only states whose reference rows all have h >= 0."""
    ref = Reference(sc)
    out = []
    while len(out) < count:
        q = sc.q0 + rng.uniform(-spread, spread, sc.q0.shape)
        t = float(rng.uniform(0, sc.duration))
        if feasible and ref.qp(q, t)[3].min() < 0:
            continue
        out.append((q, t))
    return out


# ---------------------------------------------------------------------------------------------
# Barrier rows: h and the predicted derivative
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", SPECS)
def test_barrier_rows_predict_derivative(spec: str, model: str) -> None:
    """-(G x)_r is the time derivative of b_r(q) = (|d|^2 - D^2) / 2 along the joint velocity x
    (central differences of b_r(q + tau x)), and h_r = k1 b_r(q). Capsule rows hold the link
    parameter fixed; also the true point-to-link distance's derivative (envelope) agrees."""
    sc = _load(spec, model)
    ref = Reference(sc)
    builder = Builder(sc)
    rng = np.random.default_rng(11)
    checked = 0
    for q, t in _states(sc, rng, 8, spread=1.2, feasible=False):
        qp = builder.build(q, t)
        assert qp.m == len(ref.rows(q))
        x = rng.uniform(-1, 1, qp.n) * qp.ub
        Gx = qp.G @ x
        dq = FD_STEP * x.reshape(-1, 2)
        for r, (i, j, a, b) in enumerate(_keys(qp)):
            lam = ref.link_param(q, i, j, a, b) if model == "capsules" else None
            b0 = ref.barrier(q, i, j, a, b, lam)
            np.testing.assert_allclose(qp.h[r], sc.gain * b0, rtol=1e-12, atol=1e-14)
            fd = (ref.barrier(q + dq, i, j, a, b, lam) - ref.barrier(q - dq, i, j, a, b, lam)) / (
                2 * FD_STEP
            )
            np.testing.assert_allclose(-Gx[r], fd, rtol=1e-7, atol=1e-9)
            if model == "capsules" and b0 + 0.5 * ref.D**2 > 1e-6:
                fd_true = (ref.barrier(q + dq, i, j, a, b) - ref.barrier(q - dq, i, j, a, b)) / (
                    2 * FD_STEP
                )
                np.testing.assert_allclose(-Gx[r], fd_true, rtol=1e-6, atol=1e-8)
            checked += 1
    assert checked >= 8 * sc.n_robots


@pytest.mark.parametrize("spec", SPECS)
def test_closest_row_is_minimum_distance_pair(spec: str) -> None:
    sc = _load(spec, "closest")
    ref = Reference(sc)
    builder = Builder(sc)
    rng = np.random.default_rng(12)
    for q, t in _states(sc, rng, 20, spread=1.5, feasible=False):
        qp = builder.build(q, t)
        poses = ref.fk(q)
        for r, (i, j, a, b) in enumerate(_keys(qp)):
            dist = {
                (aa, bb): np.linalg.norm(poses[i][0][aa] - poses[j][0][bb])
                for aa in range(3)
                for bb in range(3)
                if (aa, bb) != (0, 0)
            }
            assert (a, b) == min(dist, key=dist.get), (r, dist)


# ---------------------------------------------------------------------------------------------
# Objective
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", SPECS)
def test_objective_matches_loop(spec: str, model: str) -> None:
    sc = _load(spec, model, extra=["control.feedback_gain=3.5", "control.regularization=0.02"])
    ref = Reference(sc)
    builder = Builder(sc)
    rng = np.random.default_rng(13)
    for q, t in _states(sc, rng, 10, spread=2.0, feasible=False):
        qp = builder.build(q, t)
        H, f, *_ = ref.qp(q, t)
        np.testing.assert_allclose(qp.H, H, rtol=0, atol=1e-13)
        np.testing.assert_allclose(qp.f, f, rtol=0, atol=1e-13)
        np.testing.assert_allclose(qp.H_blocks[1], H[2:4, 2:4], rtol=0, atol=1e-13)
        # the objective equals 1/2 sum ||J x_i - rdot_ref_i||^2 + eps/2 ||x||^2 up to a constant
        x, y = rng.normal(size=qp.n), rng.normal(size=qp.n)
        delta = qp.objective(x) - qp.objective(y)
        want = 0.5 * x @ H @ x + f @ x - 0.5 * y @ H @ y - f @ y
        np.testing.assert_allclose(delta, want, rtol=1e-12, atol=1e-13)


# ---------------------------------------------------------------------------------------------
# The whole QP against the independent construction, solved by two different solvers
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("gain", [10.0, 1.0, 0.3])
@pytest.mark.parametrize("spec", SPECS)
def test_qp_matches_independent_construction(spec: str, model: str, gain: float) -> None:
    sc = _load(spec, model, gain=gain)
    ref = Reference(sc)
    builder = Builder(sc)
    rng = np.random.default_rng(14)
    states = _states(sc, rng, 12)
    active = 0
    for q, t in states:
        qp = builder.build(q, t)
        H, f, G, h, lb, ub, keys = ref.qp(q, t)
        # same rows (matched by their robots and features), same numbers
        assert sorted(_keys(qp)) == sorted(keys)
        order = [keys.index(k) for k in _keys(qp)]
        np.testing.assert_allclose(qp.G, G[order], rtol=0, atol=1e-13)
        np.testing.assert_allclose(qp.h, h[order], rtol=0, atol=1e-13)
        np.testing.assert_allclose(qp.H, H, rtol=0, atol=1e-13)
        np.testing.assert_allclose(qp.f, f, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(qp.lb, lb)
        np.testing.assert_array_equal(qp.ub, ub)
        assert h.min() >= 0  # x = 0 is feasible

        x_ref = _solve_quadprog(H, f, G, h, lb, ub)
        x = _solve_daqp(qp)
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-8)
        assert (qp.G @ x - qp.h).max() <= 1e-9
        free = _solve_quadprog(H, f, G[:0], h[:0], lb, ub)  # box only
        if (G @ free - h).max() > 1e-6:
            active += 1
            assert np.abs(G @ x_ref - h).min() < 1e-8  # a barrier row binds
    if gain < 10:
        assert active >= len(states) // 3, active


def test_qp_matches_independent_construction_near_contact(model: str) -> None:
    """States right at the clearance: the middle robot of paper-encounter folded toward the
    right one, with a reference pulling them together."""
    sc = _load("paper-encounter", model)
    ref = Reference(sc)
    builder = Builder(sc)
    rng = np.random.default_rng(15)
    active = 0
    tried = 0
    while active < 6:
        tried += 1
        assert tried < 4000
        q = sc.q0 + rng.uniform(-1.5, 1.5, sc.q0.shape)
        t = float(rng.uniform(0, sc.duration))
        qp = builder.build(q, t)  # only to pick states (cheap); checked against the loop below
        if qp.h.min() < -1e-12 or qp.h.min() > 0.2 * sc.gain * sc.d0**2:
            continue
        H, f, G, h, lb, ub, keys = ref.qp(q, t)
        assert h.min() >= 0
        order = [keys.index(k) for k in _keys(qp)]
        np.testing.assert_allclose(qp.G, G[order], rtol=0, atol=1e-13)
        np.testing.assert_allclose(qp.h, h[order], rtol=0, atol=1e-13)
        x_ref = _solve_quadprog(H, f, G, h, lb, ub)
        np.testing.assert_allclose(_solve_daqp(qp), x_ref, rtol=0, atol=1e-8)
        active += int(np.abs(G @ x_ref - h).min() < 1e-8)


# ---------------------------------------------------------------------------------------------
# Dense and sparse forms
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cull", [False, True])
def test_dense_and_sparse_agree(model: str, cull: bool) -> None:
    builder = Builder(_load("paper-encounter", model, gain=1.0, cull=cull))
    rng = np.random.default_rng(16)
    for q, t in _states(builder.scenario, rng, 10):
        qp = builder.build(q, t)
        np.testing.assert_array_equal(qp.H, qp.H_sparse.toarray())
        np.testing.assert_array_equal(qp.G, qp.G_sparse.toarray())
        assert qp.G_sparse.shape == (qp.m, qp.n)
        assert qp.H_sparse.shape == (qp.n, qp.n)
        # the dense forms from the row pieces, by a loop
        G = np.zeros((qp.m, qp.n))
        for r in range(qp.m):
            i, j = qp.robot_i[r], qp.robot_j[r]
            G[r, 2 * i : 2 * i + 2] = qp.a_i[r]
            G[r, 2 * j : 2 * j + 2] = qp.a_j[r]
        np.testing.assert_array_equal(qp.G, G)
        H = np.zeros((qp.n, qp.n))
        for i in range(qp.n // 2):
            H[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = qp.H_blocks[i]
        np.testing.assert_array_equal(qp.H, H)


# ---------------------------------------------------------------------------------------------
# Culling
# ---------------------------------------------------------------------------------------------

# paper-encounter with the left robot moved far away: its pairs are culled whole.
FAR = ("robots.0.base=[-20.0, 0.0]", "robots.0.trajectory.center=[-20.0, 0.35]")


@pytest.mark.parametrize(
    ("spec", "extra"),
    [
        ("paper-encounter", ()),
        ("paper-free", ()),
        ("paper-encounter", FAR),
        ("paper-encounter", ("control.qdot_max=[2.0, 4.0, 1.0, 3.0, 2.5, 0.5]",)),
    ],
    ids=["encounter", "free", "encounter-far", "encounter-limits"],
)
@pytest.mark.parametrize("gain", [10.0, 1.0])
def test_culling_keeps_solution(spec: str, extra, model: str, gain: float) -> None:
    full_b = Builder(_load(spec, model, gain=gain, cull=False, extra=extra))
    cull_b = Builder(_load(spec, model, gain=gain, cull=True, extra=extra))
    sc = full_b.scenario
    rng = np.random.default_rng(17)
    active = culled = 0
    states = _states(sc, rng, 15)
    for q, t in states:
        full, cut = full_b.build(q, t), cull_b.build(q, t)
        # cull off: every candidate row (capsules: but repeats of a point-point row)
        assert np.all(np.diff(full.row_id) > 0)
        assert full.m == full.n_candidates or model == "capsules"
        assert cut.m <= full.m
        # match the kept rows to the full QP's by robots and features
        keys = _keys(full)
        assert len(set(keys)) == len(keys)
        kept = [keys.index(k) for k in _keys(cut)]
        np.testing.assert_allclose(cut.G, full.G[kept], rtol=0, atol=0)
        np.testing.assert_allclose(cut.h, full.h[kept], rtol=0, atol=0)
        top = _box_top(full.G, full.lb, full.ub)
        dropped = np.setdiff1d(np.arange(full.m), kept)
        culled += len(dropped)
        assert np.all(top[dropped] <= full.h[dropped])  # can never bind in the box
        assert np.all(top[kept] > full.h[kept])  # could bind
        np.testing.assert_array_equal(cut.H, full.H)
        np.testing.assert_array_equal(cut.f, full.f)
        x_full, x_cut = _solve_daqp(full), _solve_daqp(cut)
        np.testing.assert_allclose(x_cut, x_full, rtol=0, atol=1e-9)
        x_qp = _solve_quadprog(cut.H, cut.f, cut.G, cut.h, cut.lb, cut.ub)
        np.testing.assert_allclose(x_qp, x_full, rtol=0, atol=1e-8)
        active += int(full.m > 0 and np.abs(full.G @ x_full - full.h).min() < 1e-9)
    assert culled > 0
    if gain < 10:
        assert active >= len(states) // 3, active


@pytest.mark.parametrize("spec", SPECS)
def test_culled_row_id_indexes_unculled_rows(spec: str, model: str) -> None:
    """row_id maps each kept row to the same row (robots, features, G row, h) of the unculled QP."""
    full_b = Builder(_load(spec, model, gain=1.0, cull=False))
    cull_b = Builder(_load(spec, model, gain=1.0, cull=True))
    rng = np.random.default_rng(18)
    for q, t in _states(full_b.scenario, rng, 10):
        full, cut = full_b.build(q, t), cull_b.build(q, t)
        assert np.all(np.diff(cut.row_id) > 0)
        at = np.searchsorted(full.row_id, cut.row_id)  # the same ids in the unculled QP
        np.testing.assert_array_equal(full.row_id[at], cut.row_id)
        np.testing.assert_array_equal(full.G[at], cut.G)
        np.testing.assert_array_equal(full.h[at], cut.h)
        np.testing.assert_array_equal(full.robot_i[at], cut.robot_i)
        np.testing.assert_array_equal(full.feature_j[at], cut.feature_j)
        np.testing.assert_array_equal(cut.candidates, full.candidates)


def _moved(x: float) -> tuple[str, ...]:
    """paper-encounter with the left robot's base (and circle) at (-x, 0)."""
    return (f"robots.0.base=[{-x!r}, 0.0]", f"robots.0.trajectory.center=[{-x!r}, 0.35]")


@pytest.mark.parametrize("gain", [10.0, 2.0])
def test_pair_culling_is_sound(model: str, gain: float) -> None:
    """Move the left robot out until cull=true drops its pair with the middle robot; just past
    that distance no row of the pair can bind in the box: arms stretched toward each other (the
    closest the pair can come), upright (tip speeds along d), or at random joint angles."""
    extra = ("safety.link_radius=0.01", "control.qdot_max=[3.0, 1.0]")

    def dropped(x: float) -> bool:
        b = Builder(_load("paper-encounter", model, gain=gain, cull=True, extra=extra + _moved(x)))
        return not any((int(i), int(j)) == (0, 1) for i, j in b.pairs)

    lo, hi = 1.2, 40.0
    assert not dropped(lo) and dropped(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if dropped(mid) else (mid, hi)
    sc = _load("paper-encounter", model, gain=gain, cull=False, extra=extra + _moved(hi))
    ref = Reference(sc)
    rng = np.random.default_rng(21)
    stretched = np.array([[0.0, 0.0], [np.pi, 0.0], [0.0, 0.0]])
    upright = np.array([[np.pi / 2, 0.0], [np.pi / 2, 0.0], [0.0, 0.0]])  # tips move along d
    states = [stretched, upright] + [rng.uniform(-np.pi, np.pi, (3, 2)) for _ in range(50)]
    for q in states:
        H, f, G, h, lb, ub, keys = ref.qp(q, 0.0)
        rows = [r for r, k in enumerate(keys) if k[:2] == (0, 1)]
        top = _box_top(G[rows], lb, ub)
        assert np.all(top <= h[rows]), (q, top - h[rows])


@pytest.mark.parametrize("extra", [(), FAR], ids=["all-pairs", "far"])
def test_row_id_indexes_candidates(model: str, extra) -> None:
    """Within one builder, row_id names the candidate row: candidates[row_id] is the row's robot
    pair, and row ids are distinct and increasing (what fixed-pattern backends rely on)."""
    b = Builder(_load("paper-encounter", model, gain=1.0, cull=True, extra=extra))
    assert b.n_candidates == ROWS_PER_PAIR[model] * len(b.pairs) == len(b.candidates)
    # with the far robot the broad phase drops its pairs: candidates (and row_id) cover the
    # kept pairs only (QP docstring); the rows still match the unculled QP's by robots and
    # features (test_culling_keeps_solution[encounter-far])
    assert len(b.pairs) == (1 if extra else 3)
    rng = np.random.default_rng(20)
    for q, t in _states(b.scenario, rng, 10):
        qp = b.build(q, t)
        assert np.all(np.diff(qp.row_id) > 0) and np.all(qp.row_id < qp.n_candidates)
        np.testing.assert_array_equal(qp.candidates[qp.row_id, 0], qp.robot_i)
        np.testing.assert_array_equal(qp.candidates[qp.row_id, 1], qp.robot_j)


# ---------------------------------------------------------------------------------------------
# The start state
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", SPECS)
def test_q0_is_feasible_and_row_counts(spec: str, model: str) -> None:
    sc = _load(spec, model)
    qp = Builder(sc).build(sc.q0, 0.0)
    n = sc.n_robots
    pairs = n * (n - 1) // 2
    assert qp.n == 2 * n
    assert qp.n_candidates == ROWS_PER_PAIR[model] * pairs
    assert qp.m == qp.n_candidates or model == "capsules"  # capsules: less repeated rows
    assert qp.G.shape == (qp.m, qp.n)
    assert np.all(qp.h >= 0)
    assert np.all(qp.lb <= 0) and np.all(qp.ub >= 0)
    assert np.all(qp.G @ np.zeros(qp.n) <= qp.h)
    # and the reference agrees on the start state's rows
    H, f, G, h, lb, ub, keys = Reference(sc).qp(sc.q0, 0.0)
    assert len(keys) == qp.m
    np.testing.assert_allclose(np.sort(qp.h), np.sort(h), rtol=0, atol=1e-13)


def test_assembled_qp_is_a_plain_frozen_value(model: str) -> None:
    """Builder.assemble fills the QP's fields without __init__: the same fields as QP(...) would
    hold, frozen, and owned by this step (the kept row buffers and the next step's QP leave an
    earlier QP untouched)."""
    import dataclasses

    sc = scenario.load("paper-encounter", ["safety.gain=1.0"], model)
    b = Builder(sc)
    qp, pose = b.assemble(sc.q0, 0.0)
    assert set(vars(qp)) == {f.name for f in dataclasses.fields(QP)}
    again = dataclasses.replace(qp)
    for f in dataclasses.fields(QP):
        np.testing.assert_array_equal(getattr(again, f.name), getattr(qp, f.name))
    with pytest.raises(dataclasses.FrozenInstanceError):
        qp.h = qp.h  # type: ignore[misc]
    kept = {f.name: getattr(qp, f.name).copy() for f in dataclasses.fields(QP)}
    points = pose.points.copy()
    q = sc.q0 + 0.3
    later, _ = b.assemble(q, 0.5)
    assert later.m and not np.array_equal(later.f, qp.f)
    for name, value in kept.items():
        np.testing.assert_array_equal(getattr(qp, name), value)
    np.testing.assert_array_equal(pose.points, points)
    assert qp.H_blocks.shape == (sc.n_robots, 2, 2) and qp.values.shape == (qp.m, 4)
    assert qp.row_id.shape == qp.robot_i.shape == (qp.m,)


@pytest.mark.parametrize("spec", ["grid-16", "line-8"])
@pytest.mark.parametrize("gain", [10.0, 1.0])
def test_disc_skip_keeps_every_row_the_row_test_keeps(spec: str, model: str, gain: float) -> None:
    """The per-step pair skip (link discs far enough apart) drops only rows each row's own cull
    test drops: the QP is identical with the skip disabled, at random joint angles; at gain 10
    the skip does drop pairs (at gain 1 no pair of these layouts is that far apart)."""
    sc = scenario.load(spec, [f"safety.gain={gain}"], model)
    skip, plain = Builder(sc), Builder(sc)
    plain._reach = np.full_like(plain._reach, np.inf)  # never skip a pair
    rng = np.random.default_rng(5)
    skipped = 0
    for _ in range(30):
        q = sc.q0 + rng.uniform(-1.5, 1.5, size=sc.q0.shape)
        a, b = skip.build(q, 0.3), plain.build(q, 0.3)
        for name in ("index", "values", "columns", "h"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        P = sc.arms.forward(q).points
        centre = P.mean(axis=1)
        radius = np.linalg.norm(P - centre[:, None], axis=2).max(axis=1)
        i, j = skip.pairs[:, 0], skip.pairs[:, 1]
        gap = np.linalg.norm(centre[i] - centre[j], axis=1) - radius[i] - radius[j]
        skipped += int((gap >= skip._reach).sum())
    assert (skipped > 0) == (gain == 10.0), skipped

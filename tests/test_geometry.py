"""Tests of scara_qp.model.geometry against brute force and independent closed forms."""

import numpy as np
import pytest

from scara_qp.model.geometry import segment_closest, segment_distance

# ---------------------------------------------------------------------------------------------
# Independent references (written here, sharing no code with the module under test).
# ---------------------------------------------------------------------------------------------


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangle abc: (..., 2) x 3 -> (...,)."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
        c[..., 0] - a[..., 0]
    )


def _in_box(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether c lies in the axis-aligned bounding box of a and b."""
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    return np.all((c >= lo) & (c <= hi), axis=-1)


def _segments_intersect(p0, p1, q0, q1) -> np.ndarray:
    """Orientation test: do the closed segments share a point (crossing, touching, overlap)?"""
    o1, o2 = np.sign(_orient(p0, p1, q0)), np.sign(_orient(p0, p1, q1))
    o3, o4 = np.sign(_orient(q0, q1, p0)), np.sign(_orient(q0, q1, p1))
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & _in_box(p0, p1, q0))
        | ((o2 == 0) & _in_box(p0, p1, q1))
        | ((o3 == 0) & _in_box(q0, q1, p0))
        | ((o4 == 0) & _in_box(q0, q1, p1))
    )
    return proper | touch


def _point_segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact distance from points x to segments [a, b] (zero-length allowed)."""
    d = b - a
    L2 = np.sum(d * d, axis=-1)
    nz = L2 > 0
    lam = np.where(nz, np.sum((x - a) * d, axis=-1) / np.where(nz, L2, 1.0), 0.0)
    lam = np.clip(lam, 0.0, 1.0)
    return np.linalg.norm(x - (a + lam[..., None] * d), axis=-1)


def _exact_reference(p0, p1, q0, q1) -> np.ndarray:
    """True 2-D segment distance: 0 if they intersect, else the best endpoint-to-segment one."""
    ends = np.minimum.reduce(
        [
            _point_segment(p0, q0, q1),
            _point_segment(p1, q0, q1),
            _point_segment(q0, p0, p1),
            _point_segment(q1, p0, p1),
        ]
    )
    return np.where(_segments_intersect(p0, p1, q0, q1), 0.0, ends)


def _dense_brute(p0, p1, q0, q1, n: int = 400, chunk: int = 8) -> np.ndarray:
    """Min distance over n x n samples (endpoints included) of each pair of segments, (K,)."""
    u = np.linspace(0.0, 1.0, n)[None, :, None]
    out = np.empty(len(p0))
    for i in range(0, len(p0), chunk):
        sl = slice(i, i + chunk)
        P = p0[sl, None, :] + u * (p1 - p0)[sl, None, :]
        Q = q0[sl, None, :] + u * (q1 - q0)[sl, None, :]
        dx = P[:, :, None, 0] - Q[:, None, :, 0]
        dy = P[:, :, None, 1] - Q[:, None, :, 1]
        out[sl] = np.sqrt(np.min(dx * dx + dy * dy, axis=(1, 2)))
    return out


def _random_pairs(rng: np.random.Generator, k: int) -> tuple[np.ndarray, ...]:
    """k random pairs: half with uniform endpoints, half with log-uniform lengths."""
    h = k // 2
    pts = rng.uniform(-1.0, 1.0, size=(4, h, 2))
    starts = rng.uniform(-1.0, 1.0, size=(2, k - h, 2))
    ang = rng.uniform(0.0, 2 * np.pi, size=(2, k - h))
    lens = 10.0 ** rng.uniform(-3.0, 0.5, size=(2, k - h))
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1) * lens[..., None]
    p0 = np.concatenate([pts[0], starts[0]])
    p1 = np.concatenate([pts[1], starts[0] + dirs[0]])
    q0 = np.concatenate([pts[2], starts[1]])
    q1 = np.concatenate([pts[3], starts[1] + dirs[1]])
    return p0, p1, q0, q1


def _frame(rng: np.random.Generator, k: int, exact: bool = False):
    """Random similarity maps local -> world, (k, 2) -> (k, 2), and their scale factors (k,).

    exact=True uses quarter-turn rotations, power-of-two scales and dyadic shifts, so that exact
    parallelism and incidence survive the map bit for bit.
    """
    if exact:
        quarter = rng.integers(0, 4, size=k)
        c = np.array([1, 0, -1, 0])[quarter].astype(float)
        s = np.array([0, 1, 0, -1])[quarter].astype(float)
        scale = 2.0 ** rng.integers(-3, 4, size=k).astype(float)
        shift = rng.integers(-64, 65, size=(k, 2)) / 16.0
    else:
        ang = rng.uniform(0.0, 2 * np.pi, size=k)
        c, s = np.cos(ang), np.sin(ang)
        scale = 10.0 ** rng.uniform(-1.0, 1.0, size=k)
        shift = rng.uniform(-5.0, 5.0, size=(k, 2))

    def to_world(x: np.ndarray) -> np.ndarray:
        rx = c * x[:, 0] - s * x[:, 1]
        ry = s * x[:, 0] + c * x[:, 1]
        return shift + scale[:, None] * np.stack([rx, ry], axis=-1)

    return to_world, scale


def _magnitude(*pts: np.ndarray) -> np.ndarray:
    """Per-case coordinate magnitude (>= 1) for absolute tolerances, (K,)."""
    return 1.0 + np.max(np.abs(np.stack(pts)), axis=(0, 2))


def _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist) -> None:
    """Finite outputs, parameters in [0, 1], points on their segments, dist = ||c1 - c2||."""
    for v in (s, t, c1, c2, dist):
        assert np.all(np.isfinite(v))
    assert np.all((s >= 0) & (s <= 1)) and np.all((t >= 0) & (t <= 1))
    mag = _magnitude(p0, p1, q0, q1)[:, None]
    assert np.all(np.abs(c1 - (p0 + s[:, None] * (p1 - p0))) <= 1e-15 * mag)
    assert np.all(np.abs(c2 - (q0 + t[:, None] * (q1 - q0))) <= 1e-15 * mag)
    np.testing.assert_allclose(dist, np.linalg.norm(c1 - c2, axis=-1), rtol=1e-14, atol=0)


def _swap(p0, p1, q0, q1, rng):
    """Randomly reverse each segment and randomly swap the two (symmetries of the problem)."""
    k = len(p0)
    rp, rq, sw = (rng.random((3, k)) < 0.5)[..., None]
    p0, p1 = np.where(rp, p1, p0), np.where(rp, p0, p1)
    q0, q1 = np.where(rq, q1, q0), np.where(rq, q0, q1)
    return np.where(sw, q0, p0), np.where(sw, q1, p1), np.where(sw, p0, q0), np.where(sw, p1, q1)


# ---------------------------------------------------------------------------------------------
# Random pairs.
# ---------------------------------------------------------------------------------------------


def test_random_pairs_vs_dense_brute_force():
    rng = np.random.default_rng(1)
    p0, p1, q0, q1 = _random_pairs(rng, 2000)
    n = 400
    dist = segment_distance(p0, p1, q0, q1)
    brute = _dense_brute(p0, p1, q0, q1, n=n)
    assert np.all(dist <= brute + 1e-12)
    # The true minimiser is within half a sample step of the grid on each segment.
    step = 0.5 * (np.linalg.norm(p1 - p0, axis=-1) + np.linalg.norm(q1 - q0, axis=-1)) / (n - 1)
    assert np.all(brute <= dist + step + 1e-12)
    # Exact lower reference: 0 when the segments cross, else the best endpoint distance.
    ref = _exact_reference(p0, p1, q0, q1)
    np.testing.assert_allclose(dist, ref, rtol=0, atol=1e-12)
    assert np.all(ref <= brute + 1e-12)


def test_random_pairs_vs_exact_reference():
    rng = np.random.default_rng(2)
    p0, p1, q0, q1 = _random_pairs(rng, 20000)
    s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    np.testing.assert_allclose(dist, _exact_reference(p0, p1, q0, q1), rtol=0, atol=1e-12)
    crossing = _segments_intersect(p0, p1, q0, q1)
    assert 0.05 < crossing.mean() < 0.95  # both regimes are exercised


def test_small_integer_grid_vs_exact_reference():
    """Integer endpoints: exact orientation tests; many collinear, parallel, touching, points."""
    rng = np.random.default_rng(3)
    p0, p1, q0, q1 = rng.integers(-2, 3, size=(4, 20000, 2)).astype(float)
    with np.errstate(all="raise"):
        s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    np.testing.assert_allclose(dist, _exact_reference(p0, p1, q0, q1), rtol=0, atol=1e-14)
    collinear = (_orient(p0, p1, q0) == 0) & (_orient(p0, p1, q1) == 0)
    assert collinear.sum() > 500 and np.all(p0 == p1, axis=-1).sum() > 500


def test_kkt_conditions():
    """Per-parameter optimality: (c1 - c2) . d1 = 0 where 0 < s < 1, right sign at the bounds."""
    rng = np.random.default_rng(4)
    p0, p1, q0, q1 = _random_pairs(rng, 20000)
    ints = rng.integers(-2, 3, size=(4, 5000, 2)).astype(float)
    p0, p1, q0, q1 = (np.concatenate([x, y]) for x, y in zip((p0, p1, q0, q1), ints, strict=True))
    s, t, c1, c2, _ = segment_closest(p0, p1, q0, q1)
    g = c1 - c2
    d1, d2 = p1 - p0, q1 - q0
    gd1 = np.sum(g * d1, axis=-1)  # half the derivative of dist^2 in s
    gd2 = -np.sum(g * d2, axis=-1)  # half the derivative of dist^2 in t
    tol = 1e-12 * _magnitude(p0, p1, q0, q1) ** 2
    for par, grad in ((s, gd1), (t, gd2)):
        inner = (par > 0) & (par < 1)
        assert np.all(np.abs(grad[inner]) <= tol[inner])
        assert np.all(grad[par == 0] >= -tol[par == 0])
        assert np.all(grad[par == 1] <= tol[par == 1])
        assert inner.sum() > 1000


def test_interior_parameters_solve_the_stationarity_system():
    """Where both parameters are interior (crossing), s, t solve p0 + s d1 = q0 + t d2 exactly."""
    rng = np.random.default_rng(5)
    p0, p1, q0, q1 = _random_pairs(rng, 20000)
    s, t, *_ = segment_closest(p0, p1, q0, q1)
    inner = (s > 0) & (s < 1) & (t > 0) & (t < 1)
    assert inner.sum() > 1000
    d1, d2 = (p1 - p0)[inner], (q1 - q0)[inner]
    A = np.stack([d1, -d2], axis=-1)  # (n, 2, 2), columns d1 and -d2
    st = np.linalg.solve(A, (q0 - p0)[inner][..., None])[..., 0]
    np.testing.assert_allclose(s[inner], st[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(t[inner], st[:, 1], rtol=0, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# Special families, built in a local frame with a known answer, then mapped to the world.
# ---------------------------------------------------------------------------------------------


def _parallel_family(rng, k, h, a, b, exact):
    """p = (a0, 0)-(a1, 0), q = (b0, h)-(b1, h) mapped; expected dist hypot(h, interval gap)."""
    to_world, scale = _frame(rng, k, exact)
    z = np.zeros(k)
    p0, p1 = to_world(np.stack([a[0], z], -1)), to_world(np.stack([a[1], z], -1))
    q0, q1 = to_world(np.stack([b[0], h], -1)), to_world(np.stack([b[1], h], -1))
    gap = np.maximum(0.0, np.maximum(b.min(0) - a.max(0), a.min(0) - b.max(0)))
    return p0, p1, q0, q1, scale * np.hypot(h, gap)


def _draw(rng, shape, exact):
    """Uniform in [-2, 2]; with exact=True, random multiples of 1/32 there instead."""
    if exact:
        return rng.integers(-64, 65, size=shape) / 32.0
    return rng.uniform(-2.0, 2.0, size=shape)


_PARALLEL_SEEDS = {"offset": 10, "collinear_overlap": 12, "collinear_disjoint": 14}


@pytest.mark.parametrize("exact", [False, True])
@pytest.mark.parametrize("family", list(_PARALLEL_SEEDS))
def test_parallel_families(family, exact):
    rng = np.random.default_rng(_PARALLEL_SEEDS[family] + exact)
    k = 4000
    # exact: dyadic local coordinates and an exact frame, so exactly parallel in floating point.
    a = np.sort(_draw(rng, (2, k), exact), axis=0)
    a[1] += 1 / 32  # p has positive length
    length = np.abs(_draw(rng, k, exact)) + 1 / 32
    h = np.zeros(k)
    if family == "offset":
        b = _draw(rng, (2, k), exact)
        h = length
    elif family == "collinear_overlap":
        start = a[0] + (a[1] - a[0]) * np.abs(_draw(rng, k, exact)) / 2  # a point of p
        b = np.stack([start, start + rng.choice([-1, 1], k) * length])
    else:
        lo = np.where(rng.random(k) < 0.5, a[0] - length - 1, a[1] + length)
        b = np.stack([lo, lo + 1])
    b = np.where(rng.random(k) < 0.5, b, b[::-1])  # random direction of q
    p0, p1, q0, q1, expected = _parallel_family(rng, k, h, a, b, exact)
    p0, p1, q0, q1 = _swap(p0, p1, q0, q1, rng)
    with np.errstate(all="raise"):
        s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    tol = (1e-14 if exact else 1e-12) * _magnitude(p0, p1, q0, q1)
    assert np.all(np.abs(dist - expected) <= tol)
    if exact:  # documented choice: s = 0 when p0 projects into the interior of q
        d2 = q1 - q0
        e = np.sum(d2 * d2, axis=-1)
        lam = np.sum((p0 - q0) * d2, axis=-1) / np.where(e > 0, e, 1.0)
        inside = (lam > 1e-9) & (lam < 1 - 1e-9) & (e > 0)
        assert family == "collinear_disjoint" or inside.sum() > 200
        assert np.all(s[inside] == 0)
        np.testing.assert_allclose(t[inside], lam[inside], rtol=0, atol=1e-12)
    if family == "collinear_overlap":
        assert np.all(np.abs(c1 - c2) <= tol[:, None])
    if family == "collinear_disjoint":
        assert np.all(expected > 0)


def test_touching_at_endpoints():
    rng = np.random.default_rng(20)
    k = 5000
    x = rng.uniform(-3, 3, size=(k, 2))
    ang_p = rng.uniform(0, 2 * np.pi, k)
    ang_q = ang_p + rng.uniform(0.05, 2 * np.pi - 0.05, k)  # never folded back onto p
    u = np.stack([np.cos(ang_p), np.sin(ang_p)], -1) * rng.uniform(0.1, 2, (k, 1))
    v = np.stack([np.cos(ang_q), np.sin(ang_q)], -1) * rng.uniform(0.1, 2, (k, 1))
    p0, p1, q0, q1 = _swap(x, x + u, x.copy(), x + v, rng)
    s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    tol = 1e-14 * _magnitude(p0, p1, q0, q1)
    assert np.all(dist <= tol)
    assert np.all(np.abs(c1 - x) <= tol[:, None]) and np.all(np.abs(c2 - x) <= tol[:, None])
    for par in (s, t):  # at an end of each segment, up to the rounding of the shared point
        assert np.all(np.minimum(par, 1 - par) <= 1e-12)


@pytest.mark.parametrize("gap", ["touching", "near"])
def test_t_junctions(gap):
    """Bar p = (-l1, 0)-(l2, 0); stem q leaves (x, h) upwards: dist h, c1 = (x, 0), c2 = q0."""
    rng = np.random.default_rng(21 + (gap == "near"))
    k = 5000
    l1, l2 = rng.uniform(0.1, 2, (2, k))
    xs = rng.uniform(-l1 + 1e-3, l2 - 1e-3)
    h = np.zeros(k) if gap == "touching" else rng.uniform(1e-6, 1, k)
    stem = np.stack([rng.uniform(-2, 2, k), rng.uniform(0.1, 2, k)], -1)
    to_world, scale = _frame(rng, k)
    z = np.zeros(k)
    p0, p1 = to_world(np.stack([-l1, z], -1)), to_world(np.stack([l2, z], -1))
    foot = to_world(np.stack([xs, z], -1))
    q0 = to_world(np.stack([xs, h], -1))
    q1 = to_world(np.stack([xs, h], -1) + stem)
    s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    tol = 1e-12 * _magnitude(p0, p1, q0, q1)
    assert np.all(np.abs(dist - scale * h) <= tol)
    assert np.all(np.abs(c1 - foot) <= tol[:, None]) and np.all(np.abs(c2 - q0) <= tol[:, None])
    np.testing.assert_allclose(s, (xs + l1) / (l1 + l2), rtol=0, atol=1e-10)
    assert np.all(t <= 1e-10)
    # The other way round (the stem as first segment) gives the same distance.
    np.testing.assert_allclose(segment_distance(q0, q1, p0, p1), dist, rtol=0, atol=1e-12)


def test_crossing():
    """p and q cross at x with known parameters: dist 0, c1 = c2 = x, s and t as built."""
    rng = np.random.default_rng(23)
    k = 5000
    x = rng.uniform(-3, 3, size=(k, 2))
    ang_p = rng.uniform(0, 2 * np.pi, k)
    ang_q = ang_p + rng.choice([-1, 1], k) * rng.uniform(0.05, np.pi - 0.05, k)
    u = np.stack([np.cos(ang_p), np.sin(ang_p)], -1)
    v = np.stack([np.cos(ang_q), np.sin(ang_q)], -1)
    al, be, ga, de = rng.uniform(0.01, 2, (4, k, 1))
    p0, p1, q0, q1 = x - al * u, x + be * u, x - ga * v, x + de * v
    s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    tol = 1e-12 * _magnitude(p0, p1, q0, q1)
    assert np.all(dist <= tol)
    assert np.all(np.abs(c1 - x) <= tol[:, None]) and np.all(np.abs(c2 - x) <= tol[:, None])
    np.testing.assert_allclose(s, (al / (al + be))[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(t, (ga / (ga + de))[:, 0], rtol=0, atol=1e-10)


@pytest.mark.parametrize("length", [0.0, 1e-30, 1e-15, 1e-9])
def test_point_segment(length):
    """p (or q) is a point, exactly or nearly: dist to q = (0, 0)-(L, 0) in closed form."""
    rng = np.random.default_rng(30)
    k = 5000
    L = rng.uniform(0.1, 2, k)
    pt = np.stack([rng.uniform(-1, 3, k), rng.uniform(-1, 1, k)], -1)
    pt[: k // 10, 1] = 0.0  # some on the segment's line
    ex = np.hypot(pt[:, 0] - np.clip(pt[:, 0], 0, L), pt[:, 1])
    to_world, scale = _frame(rng, k)
    z = np.zeros(k)
    a, b = to_world(np.stack([z, z], -1)), to_world(np.stack([L, z], -1))
    c = to_world(pt)
    c_end = c + length
    on_p = rng.random(k) < 0.5
    p0 = np.where(on_p[:, None], c, a)
    p1 = np.where(on_p[:, None], c_end, b)
    q0 = np.where(on_p[:, None], a, c)
    q1 = np.where(on_p[:, None], b, c_end)
    with np.errstate(all="raise"):
        s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    tol = 1e-12 * _magnitude(p0, p1, q0, q1)
    assert np.all(np.abs(dist - scale * ex) <= tol + 2 * length)
    assert np.all(np.abs(dist - _exact_reference(p0, p1, q0, q1)) <= tol)
    if length < 1e-12:  # below the degeneracy threshold: a point, at parameter 0
        assert np.all(np.where(on_p, s, t) == 0.0)
        assert np.all(np.where(on_p[:, None], c1, c2) == c)
    if length == 0.0:
        par_seg = np.where(on_p, t, s)
        np.testing.assert_allclose(par_seg, np.clip(pt[:, 0] / L, 0, 1), rtol=0, atol=1e-10)


def test_point_point():
    rng = np.random.default_rng(31)
    k = 5000
    a = rng.uniform(-2, 2, size=(k, 2))
    b = rng.uniform(-2, 2, size=(k, 2))
    b[: k // 5] = a[: k // 5]  # coincident points
    with np.errstate(all="raise"):
        s, t, c1, c2, dist = segment_closest(a, a, b, b)
    assert np.all(s == 0) and np.all(t == 0)
    assert np.all(c1 == a) and np.all(c2 == b)
    np.testing.assert_allclose(dist, np.hypot(*(a - b).T), rtol=1e-15, atol=0)
    assert np.all(dist[: k // 5] == 0)


@pytest.mark.parametrize("crossing", [False, True])
def test_nearly_parallel(crossing):
    """q is p's direction turned by +-1e-9 rad: compare with the exact answer in the local frame."""
    rng = np.random.default_rng(40 + crossing)
    k = 5000
    theta = rng.choice([-1e-9, 1e-9], k)
    a = np.sort(rng.uniform(-2, 2, (2, k)), axis=0)
    a[1] += 0.1
    lq = rng.uniform(0.1, 4, k)
    if crossing:
        # q passes through (xc, 0) with xc inside p, reaching both sides of p's line.
        xc = rng.uniform(a[0] + 0.01, a[1] - 0.01)
        f = rng.uniform(0.1, 0.9, k)
        bx0 = xc - f * lq * np.cos(theta)
        by0 = -f * lq * np.sin(theta)
    else:
        bx0 = rng.uniform(-3, 3, k)
        by0 = rng.choice([-1, 1], k) * rng.uniform(0.01, 1, k)
    lq0 = np.stack([bx0, by0], -1)
    lq1 = lq0 + lq[:, None] * np.stack([np.cos(theta), np.sin(theta)], -1)
    z = np.zeros(k)
    lp0, lp1 = np.stack([a[0], z], -1), np.stack([a[1], z], -1)
    expected = np.zeros(k) if crossing else _exact_reference(lp0, lp1, lq0, lq1)
    to_world, scale = _frame(rng, k)
    p0, p1, q0, q1 = to_world(lp0), to_world(lp1), to_world(lq0), to_world(lq1)
    s, t, c1, c2, dist = segment_closest(p0, p1, q0, q1)
    _check_consistent(p0, p1, q0, q1, s, t, c1, c2, dist)
    tol = 1e-12 * _magnitude(p0, p1, q0, q1)
    assert np.all(np.abs(dist - scale * expected) <= tol)


# ---------------------------------------------------------------------------------------------
# Shapes, invariances, determinism.
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shapes", "out"),
    [
        (((2,), (2,), (2,), (2,)), ()),
        (((7, 2), (7, 2), (7, 2), (7, 2)), (7,)),
        (((7, 2), (2,), (7, 2), (2,)), (7,)),
        (((5, 1, 2), (5, 1, 2), (1, 3, 2), (3, 2)), (5, 3)),
        (((5, 3, 2), (2,), (5, 3, 2), (5, 3, 2)), (5, 3)),
    ],
)
def test_broadcasting_shapes(shapes, out):
    rng = np.random.default_rng(50)
    args = [rng.uniform(-1, 1, sh) for sh in shapes]
    s, t, c1, c2, dist = segment_closest(*args)
    assert s.shape == t.shape == dist.shape == out
    assert c1.shape == c2.shape == (*out, 2)
    assert isinstance(s, np.ndarray) and isinstance(dist, np.ndarray)
    flat = [np.broadcast_to(x, (*out, 2)).reshape(-1, 2) for x in args]
    np.testing.assert_allclose(dist.reshape(-1), _exact_reference(*flat), rtol=0, atol=1e-12)
    fs, ft, fc1, fc2, _ = segment_closest(*flat)
    np.testing.assert_array_equal(s.reshape(-1), fs)
    np.testing.assert_array_equal(t.reshape(-1), ft)
    np.testing.assert_array_equal(c1.reshape(-1, 2), fc1)
    np.testing.assert_array_equal(c2.reshape(-1, 2), fc2)
    np.testing.assert_array_equal(segment_distance(*args), dist)


def test_bad_shape_raises():
    with pytest.raises(ValueError, match="shape"):
        segment_closest(np.zeros(3), np.ones(3), np.zeros(3), np.ones(3))


def test_invariances():
    """Power-of-two scaling is exact; swapping or reversing segments keeps the distance."""
    rng = np.random.default_rng(60)
    p0, p1, q0, q1 = _random_pairs(rng, 10000)
    ints = rng.integers(-2, 3, size=(4, 5000, 2)).astype(float)
    p0, p1, q0, q1 = (np.concatenate([x, y]) for x, y in zip((p0, p1, q0, q1), ints, strict=True))
    s, t, _, _, dist = segment_closest(p0, p1, q0, q1)
    for k in (2.0**-60, 2.0**-20, 2.0**30, 2.0**60):
        ks, kt, _, _, kd = segment_closest(k * p0, k * p1, k * q0, k * q1)
        np.testing.assert_array_equal(ks, s)
        np.testing.assert_array_equal(kt, t)
        np.testing.assert_array_equal(kd, k * dist)
    for args in ((q0, q1, p0, p1), (p1, p0, q0, q1), (p0, p1, q1, q0), (q1, q0, p1, p0)):
        np.testing.assert_allclose(segment_distance(*args), dist, rtol=0, atol=1e-14)
    shift = np.array([123.25, -77.5])
    shifted = segment_distance(p0 + shift, p1 + shift, q0 + shift, q1 + shift)
    np.testing.assert_allclose(shifted, dist, rtol=0, atol=1e-12)


def test_degenerate_inputs_finite_and_deterministic():
    a = np.array([0.3, -0.7])
    b = np.array([1.9, 2.2])
    far = np.array([1e6, -1e6])
    cases = [
        (a, b, a, b, 0.0),  # identical
        (a, b, b, a, 0.0),  # identical, reversed
        (a, a, a, a, 0.0),  # same point twice
        (np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.0),  # all zero
        (a, b, a, a, 0.0),  # point at an endpoint
        (far, far + 1e-9, far + [0, 1], far + [1e-9, 1], 1 - 1e-9),  # tiny, far out
        (a, b, 2 * b - a, 3 * b - 2 * a, np.linalg.norm(b - a)),  # collinear, end to end gap
        (a, b, b, 2 * b - a, 0.0),  # collinear, touching
    ]
    p0, p1, q0, q1, ex = (np.array(x, dtype=float) for x in zip(*cases, strict=True))
    with np.errstate(all="raise"):
        first = segment_closest(p0, p1, q0, q1)
        second = segment_closest(p0, p1, q0, q1)
    for x, y in zip(first, second, strict=True):
        assert np.all(np.isfinite(x))
        np.testing.assert_array_equal(x, y)
    _check_consistent(p0, p1, q0, q1, *first)
    np.testing.assert_allclose(first[4], ex, rtol=0, atol=1e-9)

"""Kinematics, inverse kinematics and trajectories against independent computations written
here: scalar loops of DESIGN.md's formulas and central finite differences. (Capsule rows'
Jacobians: tests/test_capsules.py.)"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from scara_qp.model import Arms, scenario
from scara_qp.model.trajectory import from_specs

FD_STEP = 1e-6


def _random_arms(rng: np.random.Generator, n: int) -> Arms:
    bases = rng.uniform(-2.0, 2.0, (n, 2))
    links = rng.uniform(0.05, 0.8, (n, 2))
    return Arms(bases, links)


def _fk_loop(base, links, q) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """One robot's critical points p0, p1, p2 and Jacobians J0, J1, J2 (DESIGN.md), scalar maths."""
    bx, by = float(base[0]), float(base[1])
    l1, l2 = float(links[0]), float(links[1])
    q1, q2 = float(q[0]), float(q[1])
    p0 = np.array([bx, by])
    p1 = np.array([bx + l1 * math.cos(q1), by + l1 * math.sin(q1)])
    p2 = np.array([p1[0] + l2 * math.cos(q1 + q2), p1[1] + l2 * math.sin(q1 + q2)])
    du1 = np.array([-math.sin(q1), math.cos(q1)])
    du12 = np.array([-math.sin(q1 + q2), math.cos(q1 + q2)])
    J0 = np.zeros((2, 2))
    J1 = np.zeros((2, 2))
    J1[:, 0] = l1 * du1
    J2 = np.zeros((2, 2))
    J2[:, 0] = l1 * du1 + l2 * du12
    J2[:, 1] = l2 * du12
    return [p0, p1, p2], [J0, J1, J2]


# ---------------------------------------------------------------------------------------------
# Forward kinematics and Jacobians
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_forward_matches_per_robot_loop(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    arms = _random_arms(rng, n)
    q = rng.uniform(-2 * np.pi, 2 * np.pi, (n, 2))
    pose = arms.forward(q)
    assert pose.points.shape == (n, 3, 2)
    assert pose.jac.shape == (n, 3, 2, 2)
    for i in range(n):
        pts, jacs = _fk_loop(arms.bases[i], arms.links[i], q[i])
        for k in range(3):
            np.testing.assert_allclose(pose.points[i, k], pts[k], rtol=0, atol=1e-14)
            np.testing.assert_allclose(pose.jac[i, k], jacs[k], rtol=0, atol=1e-14)
        np.testing.assert_allclose(pose.end_effector[i], pts[2], rtol=0, atol=1e-14)
        # the end effector lies in the annulus [|l1 - l2|, l1 + l2]
        r = np.linalg.norm(pts[2] - pts[0])
        assert arms.inner_reach[i] - 1e-12 <= r <= arms.reach[i] + 1e-12


@pytest.mark.parametrize("seed", range(5))
def test_jacobians_match_central_differences(seed: int) -> None:
    """d p[i, k] / d q[j, m] by central differences, for every robot pair (i, j): the Jacobian
    of robot i, and zero across robots."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 6))
    arms = _random_arms(rng, n)
    q = rng.uniform(-np.pi, np.pi, (n, 2))
    jac = arms.forward(q).jac
    for j in range(n):
        for m in range(2):
            dq = np.zeros((n, 2))
            dq[j, m] = FD_STEP
            fd = (arms.forward(q + dq).points - arms.forward(q - dq).points) / (2 * FD_STEP)
            for i in range(n):
                want = jac[i, :, :, m] if i == j else np.zeros((3, 2))
                np.testing.assert_allclose(fd[i], want, rtol=0, atol=1e-7)


# ---------------------------------------------------------------------------------------------
# Inverse kinematics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("branch", [1.0, -1.0])
def test_inverse_roundtrip_interior(seed: int, branch: float) -> None:
    rng = np.random.default_rng(200 + seed)
    n = 64
    arms = _random_arms(rng, n)
    lo, hi = arms.inner_reach, arms.reach
    # strictly inside the annulus, so sign(q2) is defined
    r = lo + (hi - lo) * rng.uniform(0.01, 0.99, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    targets = arms.bases + r[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    elbow = np.full(n, branch)
    q = arms.inverse(targets, elbow)
    for i in range(n):
        pts, _ = _fk_loop(arms.bases[i], arms.links[i], q[i])
        np.testing.assert_allclose(pts[2], targets[i], rtol=0, atol=1e-12)
    np.testing.assert_allclose(arms.forward(q).end_effector, targets, rtol=0, atol=1e-12)
    assert np.all(np.sign(q[:, 1]) == branch)
    # the two branches are mirror images: same target, opposite q2
    q_other = arms.inverse(targets, -elbow)
    np.testing.assert_allclose(q_other[:, 1], -q[:, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(arms.forward(q_other).end_effector, targets, rtol=0, atol=1e-12)


def test_inverse_mixed_branches_per_robot() -> None:
    rng = np.random.default_rng(300)
    n = 40
    arms = _random_arms(rng, n)
    r = arms.inner_reach + (arms.reach - arms.inner_reach) * rng.uniform(0.05, 0.95, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    targets = arms.bases + r[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    elbow = rng.choice([-1.0, 1.0], n)
    q = arms.inverse(targets, elbow)
    np.testing.assert_allclose(arms.forward(q).end_effector, targets, rtol=0, atol=1e-12)
    assert np.all(np.sign(q[:, 1]) == elbow)


@pytest.mark.parametrize("branch", [1.0, -1.0])
def test_inverse_on_annulus_boundary(branch: float) -> None:
    """Outer rim (arm straight, q2 = 0) and inner rim (arm folded, |q2| = pi), including
    l1 < l2, l1 > l2 and l1 = l2 (inner rim = the base itself)."""
    rng = np.random.default_rng(400)
    n = 30
    arms = _random_arms(rng, n)
    links = arms.links.copy()
    links[:5, 1] = links[:5, 0]  # l1 == l2
    arms = Arms(arms.bases, links)
    theta = rng.uniform(-np.pi, np.pi, n)
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    elbow = np.full(n, branch)

    outer = arms.bases + arms.reach[:, None] * u
    q = arms.inverse(outer, elbow)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(arms.forward(q).end_effector, outer, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q[:, 1], 0.0, rtol=0, atol=1e-6)

    inner = arms.bases + arms.inner_reach[:, None] * u
    q = arms.inverse(inner, elbow)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(arms.forward(q).end_effector, inner, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(q[:, 1]), np.pi, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Trajectories
# ---------------------------------------------------------------------------------------------


def _circle(center, radius, period, phase, direction, t):
    s = 1.0 if direction == "ccw" else -1.0
    a = phase + s * 2 * math.pi * t / period
    return np.array([center[0] + radius * math.cos(a), center[1] + radius * math.sin(a)])


def _line(start, end, period, t):
    """start -> end at constant speed over the first half period, back over the second."""
    tau = t / period - math.floor(t / period)
    w = 2 * tau if tau < 0.5 else 2 - 2 * tau
    return np.array([start[0] + w * (end[0] - start[0]), start[1] + w * (end[1] - start[1])])


def _reference(spec: dict, t: float) -> np.ndarray:
    if spec["kind"] == "circle":
        return _circle(
            spec["center"], spec["radius"], spec["period"], spec["phase"], spec["direction"], t
        )
    if spec["kind"] == "line":
        return _line(spec["start"], spec["end"], spec["period"], t)
    return np.array(spec["point"], dtype=float)


def _random_specs(rng: np.random.Generator, n: int) -> list[dict]:
    specs = []
    for k in range(n):
        kind = ("circle", "line", "hold")[k % 3]
        if kind == "circle":
            specs.append(
                {
                    "kind": "circle",
                    "center": list(rng.uniform(-1, 1, 2)),
                    "radius": float(rng.uniform(0.01, 0.5)),
                    "period": float(rng.uniform(0.5, 10)),
                    "phase": float(rng.uniform(-np.pi, np.pi)),
                    "direction": str(rng.choice(["ccw", "cw"])),
                }
            )
        elif kind == "line":
            specs.append(
                {
                    "kind": "line",
                    "start": list(rng.uniform(-1, 1, 2)),
                    "end": list(rng.uniform(-1, 1, 2)),
                    "period": float(rng.uniform(0.5, 10)),
                }
            )
        else:
            specs.append({"kind": "hold", "point": list(rng.uniform(-1, 1, 2))})
    return specs


@pytest.mark.parametrize("seed", range(3))
def test_trajectory_positions_match_formulas(seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    specs = _random_specs(rng, 9)
    traj = from_specs(specs)
    times = np.concatenate([[0.0], rng.uniform(0, 30, 40)])
    for t in times:
        r, _ = traj(float(t))
        assert r.shape == (len(specs), 2)
        for i, spec in enumerate(specs):
            np.testing.assert_allclose(r[i], _reference(spec, float(t)), rtol=0, atol=1e-12)
    # vectorised times agree with scalar calls
    r_all, rdot_all = traj(times)
    assert r_all.shape == (len(times), len(specs), 2)
    for k, t in enumerate(times):
        r, rdot = traj(float(t))
        np.testing.assert_allclose(r_all[k], r, rtol=0, atol=1e-14)
        np.testing.assert_allclose(rdot_all[k], rdot, rtol=0, atol=1e-14)


def test_trajectory_landmarks() -> None:
    """Circle at t = 0 sits at phase; ccw turns counter-clockwise; line starts at start, is at
    end at half period and back at start at a full period; hold never moves."""
    specs = [
        {"kind": "circle", "center": [0.1, 0.2], "radius": 0.3, "period": 4.0, "phase": 0.0,
         "direction": "ccw"},
        {"kind": "circle", "center": [0.1, 0.2], "radius": 0.3, "period": 4.0, "phase": 0.0,
         "direction": "cw"},
        {"kind": "line", "start": [0.0, 0.0], "end": [1.0, -2.0], "period": 2.0},
        {"kind": "hold", "point": [0.5, 0.25]},
    ]  # fmt: skip
    traj = from_specs(specs)
    r, rdot = traj(0.0)
    np.testing.assert_allclose(r[0], [0.4, 0.2], atol=1e-15)
    np.testing.assert_allclose(r[1], [0.4, 0.2], atol=1e-15)
    np.testing.assert_allclose(r[2], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(r[3], [0.5, 0.25], atol=1e-15)
    # quarter period: ccw at the top, cw at the bottom
    r, _ = traj(1.0)
    np.testing.assert_allclose(r[0], [0.1, 0.5], atol=1e-14)
    np.testing.assert_allclose(r[1], [0.1, -0.1], atol=1e-14)
    np.testing.assert_allclose(r[2], [1.0, -2.0], atol=1e-14)  # half the line's period: at end
    np.testing.assert_allclose(traj(0.5)[0][2], [0.5, -1.0], atol=1e-14)
    # speed of the circle is 2 pi radius / period, of the line 2 |end - start| / period
    np.testing.assert_allclose(np.linalg.norm(rdot[:2], axis=1), 2 * np.pi * 0.3 / 4.0)
    np.testing.assert_allclose(rdot[2], [1.0, -2.0], atol=1e-14)
    np.testing.assert_allclose(rdot[3], [0.0, 0.0], atol=0)
    for t, want in ((1.0, [1.0, -2.0]), (2.0, [0.0, 0.0]), (3.0, [1.0, -2.0]), (4.0, [0, 0])):
        np.testing.assert_allclose(traj(t)[0][2], want, atol=1e-12)
    _, rdot = traj(1.5)
    np.testing.assert_allclose(rdot[2], [-1.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(traj(1.5)[0][3], [0.5, 0.25], atol=0)


@pytest.mark.parametrize("seed", range(3))
def test_trajectory_velocity_matches_central_differences(seed: int) -> None:
    rng = np.random.default_rng(600 + seed)
    specs = _random_specs(rng, 9)
    traj = from_specs(specs)
    step = 1e-6
    checked = 0
    for t in rng.uniform(0, 30, 60):
        _, rdot = traj(float(t))
        fd = (traj(float(t) + step)[0] - traj(float(t) - step)[0]) / (2 * step)
        for i, spec in enumerate(specs):
            if spec["kind"] == "line":
                tau = (t / spec["period"]) % 0.5  # turning points at tau = 0 and 1/2
                if min(tau, 0.5 - tau) * spec["period"] < 10 * step:
                    continue
            # reference derivative from the test's own formula, too
            ref = (_reference(spec, t + step) - _reference(spec, t - step)) / (2 * step)
            np.testing.assert_allclose(rdot[i], fd[i], rtol=0, atol=1e-7)
            np.testing.assert_allclose(rdot[i], ref, rtol=0, atol=1e-7)
            checked += 1
    assert checked > 400


def test_trajectory_from_scenario_schema() -> None:
    """The specs the scenario schema produces (defaults filled in) give the same paths."""
    sc = scenario.load("paper-encounter")
    specs = [r["trajectory"] for r in sc.raw["robots"]]
    for t in (0.0, 0.37, 2.5, 7.1):
        r, _ = sc.trajectories(t)
        for i, spec in enumerate(specs):
            np.testing.assert_allclose(r[i], _reference(spec, t), rtol=0, atol=1e-12)


def test_kernel_cache_folder_follows_the_sources(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """numba's cache is keyed on the caller's file alone; jit keys its folder on a digest of
    every source of the package: the same folder for the same sources (under NUMBA_CACHE_DIR
    when set), another one once any source changes."""
    from scara_qp.core import jit

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    first = jit._cache_dir()
    assert first is not None and Path(first).parent == tmp_path
    assert len(Path(first).name) == 16 and jit._cache_dir() == first
    read_bytes = Path.read_bytes
    monkeypatch.setattr(
        Path, "read_bytes", lambda p: read_bytes(p) + (b"#" if p.name == "geometry.py" else b"")
    )
    assert jit._cache_dir() not in (None, first)

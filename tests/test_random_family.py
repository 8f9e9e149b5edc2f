"""random-N:seed=S: every guarantee of the generator checked by an independent computation
(hypothesis over N and S), the same name giving the same bytes, and `scara-qp generate`."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scara_qp import ConfigError, load
from scara_qp.cli import main
from scara_qp.model.generate import RANDOM, RANDOM_N, _fits, random_markdown
from scara_qp.study.sweep import digest

SETTINGS = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return float(np.linalg.norm(p - a - t * (b - a)))


def segments_cross(a, b, c, d) -> bool:
    def side(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    return side(a, b, c) * side(a, b, d) < 0 and side(c, d, a) * side(c, d, b) < 0


def link_distance(a, b, c, d) -> float:
    """Two segments in the plane: 0 if they cross, else the nearest endpoint-to-segment."""
    if segments_cross(a, b, c, d):
        return 0.0
    return min(point_segment(a, c, d), point_segment(b, c, d), point_segment(c, a, b),
               point_segment(d, a, b))  # fmt: skip


def joints(sc, q: np.ndarray) -> np.ndarray:
    """(N, 3, 2) base, elbow, end effector from the kinematics written out."""
    b, l1, l2 = sc.arms.bases, sc.arms.links[:, :1], sc.arms.links[:, 1:]
    elbow = b + l1 * np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], 1)
    ee = elbow + l2 * np.stack([np.cos(q[:, 0] + q[:, 1]), np.sin(q[:, 0] + q[:, 1])], 1)
    return np.stack([b, elbow, ee], 1)


@SETTINGS
@given(n=st.integers(*RANDOM_N), seed=st.integers(0, 10**6))
def test_random_scenarios_keep_every_guarantee(n: int, seed: int) -> None:
    sc = load(f"random-{n}:seed={seed}")
    assert sc.n_robots == n and sc.name == f"random-{n}:seed={seed}"
    # valid start: every pair's critical points and links at least d0 + margin apart
    P = joints(sc, sc.q0)
    np.testing.assert_allclose(P[:, 2], sc.trajectories(0.0)[0], atol=1e-9)  # on its path
    need = sc.d0 + RANDOM["start_margin"] - 1e-9
    for i in range(n):
        for j in range(i + 1, n):
            for a in range(3):
                for b in range(3):
                    if a or b:
                        assert np.linalg.norm(P[i, a] - P[j, b]) >= need
            for a in range(2):
                for b in range(2):
                    assert link_distance(P[i, a], P[i, a + 1], P[j, b], P[j, b + 1]) >= need
    # reachable over the whole run, reach_margin inside each annulus
    t = np.linspace(0.0, sc.duration, 3001)
    dist = np.linalg.norm(sc.trajectories(t)[0] - sc.arms.bases, axis=-1)
    m = RANDOM["reach_margin"] - 1e-9
    assert (dist <= sc.arms.reach - m).all() and (dist >= sc.arms.inner_reach + m).all()
    # an encounter: some pair's desired critical points come within d0 (IK per time, one robot
    # at a time, on the start's elbow branch)
    closest = np.inf
    elbow = np.where(sc.q0[:, 1] < 0, -1.0, 1.0)
    for target in sc.trajectories(np.linspace(0.0, sc.duration, 401))[0]:
        d = target - sc.arms.bases
        l1, l2 = sc.arms.links[:, 0], sc.arms.links[:, 1]
        c2 = np.clip((np.sum(d**2, 1) - l1**2 - l2**2) / (2 * l1 * l2), -1, 1)
        q2 = elbow * np.arccos(c2)
        q1 = np.arctan2(d[:, 1], d[:, 0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        Q = joints(sc, np.stack([q1, q2], 1))
        pd = np.linalg.norm(Q[:, :, None, None] - Q[None, None], axis=-1)  # (N, 3, N, 3)
        pd[np.arange(n), :, np.arange(n), :] = np.inf  # a robot with itself
        pd[:, 0, :, 0] = np.inf  # base-base never moves
        closest = min(closest, pd.min())
    assert closest < sc.d0
    # the documented distribution
    lo1, hi1 = RANDOM["l1"]
    assert ((sc.arms.links[:, 0] >= lo1) & (sc.arms.links[:, 0] <= hi1)).all()
    assert RANDOM["d0"][0] <= sc.d0 <= RANDOM["d0"][1]


@SETTINGS
@given(n=st.integers(*RANDOM_N), seed=st.integers(0, 10**6))
def test_same_name_same_bytes_and_generate_rereads(n: int, seed: int, tmp_path_factory) -> None:
    name = f"random-{n}:seed={seed}"
    a, b = load(name).to_toml(), load(name).to_toml()
    assert a == b
    path = tmp_path_factory.mktemp("gen") / "s.toml"
    assert main(["generate", name, "--out", str(path)]) == 0
    assert path.read_text() == a
    again = load(str(path))
    assert again.to_toml() == a and digest(again) == digest(load(name))


def test_seed_defaults_to_zero_and_seeds_differ() -> None:
    assert load("random-4").to_toml() == load("random-4:seed=0").to_toml()
    assert load("random-4:seed=1").to_toml() != load("random-4:seed=0").to_toml()


def test_bytes_do_not_depend_on_the_process(tmp_path: Path) -> None:
    """A fresh interpreter writes the same file; and one file's digest is pinned, so a change
    of the generator (or of numpy's streams) that would change every population shows here."""
    path = tmp_path / "r.toml"
    subprocess.run(
        [sys.executable, "-m", "scara_qp.cli", "generate", "random-5:seed=3", "--out", str(path)],
        check=True,
        capture_output=True,
    )
    assert path.read_text() == load("random-5:seed=3").to_toml()
    assert hashlib.sha256(path.read_bytes()).hexdigest()[:16] == PINNED


PINNED = "da1b8d971c0fd810"  # sha256 of random-5:seed=3 as generated at this commit


@pytest.mark.parametrize("name", ["random-1", "random-33:seed=2", "random-4:seed=-1"])
def test_out_of_range_names_are_refused(name: str) -> None:
    with pytest.raises(ConfigError):
        load(name)


@pytest.mark.parametrize(
    "args, message",
    [
        (["random-3", "--out", "x.txt"], "must end in .toml"),
        (["random-99", "--out", "x.toml"], "N must be in 2..32"),
    ],
)
def test_generate_refuses_bad_input(args, message, tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["generate", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_generate_writes_line_and_grid_families(tmp_path: Path) -> None:
    for name in ("line-4", "grid-9"):
        path = tmp_path / f"{name}.toml"
        assert main(["generate", name, "--out", str(path)]) == 0
        assert load(str(path)).to_toml() == load(name).to_toml()


def test_readme_states_the_distribution_the_generator_draws() -> None:
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    assert random_markdown() in readme
    for value in RANDOM.values():
        assert str(value) in random_markdown()


@pytest.mark.parametrize(
    "centre, radius, fits",
    [
        (0.42, 0.10, True),  # 0.32 .. 0.52 m: 3 cm inside the outer edge 0.55 m
        (0.44, 0.10, False),  # reaches 0.54 m: inside the annulus, not reach_margin inside
        (0.18, 0.10, True),  # from 0.08 m: 3 cm beyond the inner edge 0.05 m
        (0.16, 0.10, False),  # from 0.06 m: inside, but not reach_margin beyond the inner edge
    ],
)
def test_a_drawn_path_must_stay_the_margin_inside_the_annulus(centre, radius, fits) -> None:
    """The draw's own test (_fits) on one arm, links 0.3 and 0.25 m (annulus 0.05 to 0.55 m),
    circles about (centre, 0): within 2 cm (reach_margin) of either edge is refused. A margin
    applied outward would keep paths that leave the reachable annulus's safe inside."""
    assert RANDOM["reach_margin"] == 0.02
    path = {"kind": "circle", "center": [centre, 0.0], "radius": radius, "period": 2.0,
            "phase": 0.0, "direction": "ccw"}  # fmt: skip
    robot = {"base": [0.0, 0.0], "links": [0.3, 0.25], "elbow": "positive", "trajectory": path}
    assert _fits([robot], 0.03) is fits

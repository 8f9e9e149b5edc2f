"""Fuzzing (issue: reliability): random valid scenarios, every backend, a few hundred steps.

Hypothesis builds the raw scenario table the way model/generate.py does (bases on a jittered grid,
so distinct; one circle, line or hold per robot inside its reachable annulus; q0 from IK;
allow_unsafe_start = false), and lets scenario.validate filter what it rejects (an unsafe start,
a line that cuts the inner hole). Each scenario runs 200 steps (dt 1e-3, duration 0.2) with
every registered backend at its default settings: no exception, nothing non-finite, commands
inside the velocity box. For exact backends (REGISTRY[name].exact) the barrier rows hold, to
VIOLATION_TOL, at every step the backend said solved and no fallback was taken. That is checked
at the harness's "high" profile (eps = 1e-9) for a backend with the eps knob (but see
EXACT_AT_DEFAULT), and at the default for one without (quadprog, qpsolvers-naive): at its
default a solver may stop at its own tolerance. ProxQP (eps_abs = 1e-5) leaves rows violated by
about 2e-6 on the dense scene below and says solved: true to its settings, and the harness's
success check (residuals under the profile's tolerance) does not count such steps.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
import tomllib
import warnings
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from scara_qp import ConfigError, Trace, simulate
from scara_qp.backends import PROFILES, REGISTRY, Status, available, make_backend
from scara_qp.model import scenario
from scara_qp.simulation.simulate import FALLBACKS

BACKENDS = available()
EXACT = [b for b in BACKENDS if REGISTRY[b].exact]
VIOLATION_TOL = 1e-6  # [-] barrier rows of an exact backend's solved answer
HIGH_EPS = PROFILES["high"]  # the harness's "high" profile, 1e-9
# An exact backend whose default stopping rule already bounds (G x - h)+ by VIOLATION_TOL when it
# says solved: rnn-converged stops at a natural residual |lam - (lam + G x - h)+| < 1e-6
# (backends/rnn.py), so it is checked at its default (its eps = 1e-9 run costs seconds).
EXACT_AT_DEFAULT = {"rnn-converged"}
MARGIN = 0.01  # [m] paths keep this far inside the reachable annulus
STATUSES = {s.value for s in Status}


def _f(x: float, digits: int = 6) -> float:
    """A plain float with few digits: the scenario stays readable in a failure report."""
    return round(float(x), digits)


def _polar(base: list[float], r: float, theta: float) -> list[float]:
    return [_f(base[0] + r * math.cos(theta)), _f(base[1] + r * math.sin(theta))]


@st.composite
def trajectories(draw: st.DrawFn, base: list[float], inner: float, outer: float) -> dict:
    """A circle, line or hold of one robot, drawn inside its annulus [inner, outer] [m]."""
    lo, hi = inner + MARGIN, outer - MARGIN
    kind = draw(st.sampled_from(["circle", "line", "hold"]))
    theta = draw(st.floats(-math.pi, math.pi))
    if kind == "hold":
        return {"kind": "hold", "point": _polar(base, draw(st.floats(lo, hi)), theta)}
    if kind == "line":
        r1, r2 = draw(st.floats(lo, hi)), draw(st.floats(lo, hi))
        turn = draw(st.floats(-0.4, 0.4))  # a short chord: rarely cuts the inner hole
        return {
            "kind": "line",
            "start": _polar(base, r1, theta),
            "end": _polar(base, r2, theta + turn),
            "period": _f(draw(st.floats(0.5, 8.0))),
        }
    rc = draw(st.floats(lo + 0.005, hi - 0.005))
    radius = draw(st.floats(0.1, 1.0)) * min(rc - lo, hi - rc)
    return {
        "kind": "circle",
        "center": _polar(base, rc, theta),
        "radius": _f(max(radius, 1e-3)),
        "period": _f(draw(st.floats(1.0, 10.0))),
        "phase": _f(draw(st.floats(-math.pi, math.pi))),
        "direction": draw(st.sampled_from(["ccw", "cw"])),
    }


@st.composite
def raw_scenarios(draw: st.DrawFn) -> dict[str, Any]:
    """The raw TOML table of a random scenario with 2 to 8 robots."""
    n = draw(st.integers(2, 8))
    cols = draw(st.integers(1, n))
    spacing = draw(st.floats(0.35, 0.9))  # [m] > 2 * jitter: the bases are distinct
    robots = []
    for k in range(n):
        row, col = divmod(k, cols)
        base = [
            _f(col * spacing + draw(st.floats(-0.05, 0.05))),
            _f(row * spacing + draw(st.floats(-0.05, 0.05))),
        ]
        links = [_f(draw(st.floats(0.15, 0.4))), _f(draw(st.floats(0.1, 0.35)))]
        inner, outer = abs(links[0] - links[1]), links[0] + links[1]
        robots.append(
            {
                "base": base,
                "links": links,
                "elbow": draw(st.sampled_from(["positive", "negative"])),
                "trajectory": draw(trajectories(base, inner, outer)),
            }
        )
    return {
        "name": "fuzz",
        "dt": 0.001,
        "duration": 0.2,
        "safety": {
            "model": draw(st.sampled_from(list(scenario.MODELS))),
            "d0": _f(draw(st.floats(0.01, 0.05))),
            "gain": _f(draw(st.floats(1.0, 20.0))),
            "link_radius": _f(draw(st.floats(0.0, 0.02))),
            "allow_unsafe_start": False,
            "cull": draw(st.booleans()),
        },
        "control": {
            "feedback_gain": _f(draw(st.floats(0.0, 10.0))),
            "regularization": _f(draw(st.floats(1e-4, 1e-2)), 8),
            "qdot_max": _f(draw(st.floats(1.0, 5.0))),
        },
        "robots": robots,
    }


def check_trace(tr: Trace, sc: scenario.Scenario, backend: str, exact: bool) -> None:
    """Robustness checks of any run; with exact, also the barrier rows of solved steps."""
    S = sc.n_steps
    assert tr.n_steps == S == 200
    for name in ("q", "dq", "ee"):
        assert np.isfinite(getattr(tr, name)).all(), f"{backend}: non-finite {name}"
    # the command never leaves the velocity box, whatever the backend or the fallback did
    assert (np.abs(tr.dq) <= sc.qdot_max + 1e-12).all(), backend
    assert set(tr.status.astype(str)) <= STATUSES, backend
    assert ((tr.fallback >= 0) & (tr.fallback < len(FALLBACKS))).all()
    # a stopped step applies exactly zero
    assert (tr.dq[tr.fallback == FALLBACKS.index("stop")] == 0).all()
    if exact:
        solved = (tr.fallback == 0) & (tr.status.astype(str) == Status.SOLVED.value)
        worst = tr.max_violation[solved].max(initial=0.0)
        assert worst <= VIOLATION_TOL, f"{backend}: barrier violated by {worst:.3g}"


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(raw=raw_scenarios())
def test_random_valid_scenarios_run_with_every_backend(raw: dict[str, Any]) -> None:
    try:
        sc = scenario.validate(raw, "fuzz")
    except ConfigError:
        assume(False)  # an unsafe start or an unreachable line: not a valid scenario
        raise
    # the generated table is valid and survives its own TOML round trip
    assert scenario.validate(tomllib.loads(sc.to_toml()), "fuzz").raw == sc.raw
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solvers' chatter on hard steps is not a failure
        for backend in BACKENDS:
            run_and_check(sc, backend)


def run_and_check(sc: scenario.Scenario, backend: str) -> list[Trace]:
    """The default run of a backend (and its high-accuracy run, for an exact backend with an
    eps knob), each checked; returns the traces."""
    cls = REGISTRY[backend]
    high = cls.exact and "eps" in cls.options and backend not in EXACT_AT_DEFAULT
    default = simulate(sc, make_backend(backend))
    check_trace(default, sc, backend, exact=cls.exact and not high)
    traces = [default]
    if high:
        high = simulate(sc, make_backend(backend, eps=HIGH_EPS))
        check_trace(high, sc, f"{backend}:eps={PROFILES['high']}", exact=True)
        traces.append(high)
    return traces


def test_strategy_covers_the_space() -> None:
    """The strategy reaches 2 and 8 robots, every model and every trajectory kind, and most
    draws are valid (the filter rejects a minority): a strategy that collapsed to one corner
    would make the fuzz test above pass vacuously."""
    seen_n, seen_models, seen_kinds, valid, total = set(), set(), set(), 0, 0

    @settings(max_examples=150, deadline=None, derandomize=True, database=None)
    @given(raw=raw_scenarios())
    def collect(raw: dict[str, Any]) -> None:
        nonlocal valid, total
        total += 1
        seen_n.add(len(raw["robots"]))
        seen_models.add(raw["safety"]["model"])
        seen_kinds.update(r["trajectory"]["kind"] for r in raw["robots"])
        try:
            scenario.validate(raw, "fuzz")
            valid += 1
        except ConfigError:
            pass

    collect()
    assert {2, 8} <= seen_n
    assert seen_models == set(scenario.MODELS)
    assert seen_kinds == {"circle", "line", "hold"}
    assert valid >= total // 2, (valid, total)


@pytest.mark.parametrize("backend", EXACT)
def test_exact_backends_hold_the_barrier_on_a_dense_random_scene(backend: str) -> None:
    """One fixed, crowded scene (8 robots, spacing 0.4 m) where barriers bind within 200 steps:
    the violation check of the fuzz test is not vacuous there."""
    raw = dense_scene()
    sc = scenario.validate(raw, "dense")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traces = run_and_check(sc, backend)
    for tr in traces:
        assert (tr.active > 0).mean() > 0.5  # barrier rows bind on most steps


def dense_scene() -> dict[str, Any]:
    """8 robots in one row, 0.4 m apart, neighbours' end effectors moving toward each other."""
    robots = []
    for k in range(8):
        base = [0.4 * k, 0.0]
        robots.append(
            {
                "base": base,
                "links": [0.3, 0.25],
                "elbow": "positive" if k % 2 == 0 else "negative",
                "trajectory": {
                    "kind": "line",
                    "start": [base[0] + (0.05 if k % 2 == 0 else -0.05), 0.3],
                    "end": [base[0] + (0.2 if k % 2 == 0 else -0.2), 0.3],
                    "period": 0.4,
                },
            }
        )
    return {
        "dt": 0.001,
        "duration": 0.2,
        "safety": {"model": "points", "d0": 0.05, "gain": 10.0},
        "robots": robots,
    }


# ---- CLI argument strings: backend specs, --set paths and values --------------------------------
# Every command line below either runs (exit 0) or is refused with exit 2 and one message line;
# none raises, none prints a traceback, none writes outside its --out folder. Runs are kept short:
# duration 0.01 s unless an override changes it, and the memory guard (at 20 kB, about 60 steps
# of paper-encounter) refuses any longer one.

FIELDS = [
    "dt",
    "duration",
    "name",
    "description",
    "safety.model",
    "safety.d0",
    "safety.gain",
    "safety.link_radius",
    "safety.allow_unsafe_start",
    "safety.cull",
    "control.feedback_gain",
    "control.regularization",
    "control.qdot_max",
    "robots.0.base",
    "robots.1.links",
    "robots.2.q0",
    "robots.0.elbow",
    "robots.1.trajectory.kind",
    "robots.1.trajectory.radius",
    "robots.0.trajectory.period",
    "robots.2.trajectory.center",
    "robots.9.q0",
    "robots.x.base",
    "robots.0",
    "safety",
    "nosuch.key",
]
TOML_VALUES = st.one_of(
    st.floats(1e-3, 2.0).map(repr),  # plausible for most numeric fields: some runs happen
    st.floats(1e-3, 2.0).map(repr),
    st.lists(st.floats(-0.7, 0.7).map(repr), min_size=2, max_size=2).map(
        lambda v: f"[{', '.join(v)}]"
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(
        [
            "true",
            '"points"',
            '"capsules"',
            '"hold"',
            '"negative"',
            "[0.1, 0.2]",
            "[1e308, 0]",
            "[1e-300, 2e-300]",
            "[]",
            "[0.3]",
            "[0.3, 0.25, 1]",
            "{}",
            "5e-324",
            "1e-300",
            "0.0005",
            "1e5",
            "nan",
            "-inf",
            '"',
            "[",
            "",
        ]
    ),
    st.text(max_size=10),
)
KNOWN_ITEMS = st.tuples(st.sampled_from(FIELDS), TOML_VALUES).map("=".join)
VALID_ITEMS = st.sampled_from(
    [
        "safety.d0=0.02",
        "safety.gain=5",
        'safety.model="capsules"',
        "safety.link_radius=0.01",
        "safety.cull=false",
        "control.qdot_max=[2, 2.5]",
        "control.feedback_gain=0",
        'robots.0.elbow="negative"',
        "dt=0.002",
        "duration=0.02",
    ]
)
SET_ITEMS = st.one_of(
    VALID_ITEMS,
    VALID_ITEMS,
    KNOWN_ITEMS,
    KNOWN_ITEMS,
    KNOWN_ITEMS,
    st.tuples(st.text(alphabet="abrots.019_ =", max_size=14), TOML_VALUES).map("=".join),
    st.text(max_size=20),
)
OPTION_NAMES = sorted({k for cls in REGISTRY.values() for k in cls.options} | {"bogus"})
OPTION_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**25), 10**25).map(str),
    st.sampled_from(["true", "no", "0", "1e30", "99999999999999999999", "1e-300", "1e12", ""]),
    st.text(max_size=6),
)
SPECS = st.one_of(
    st.sampled_from(BACKENDS),
    st.tuples(st.sampled_from(BACKENDS), st.sampled_from(OPTION_NAMES), st.floats(1e-9, 1e4)).map(
        lambda t: f"{t[0]}:{t[1]}={t[2]!r}"
    ),
    st.tuples(
        st.sampled_from([*BACKENDS, "nosuch", " daqp", "qpsolvers:daqp", "qpsolvers:nosuch", ""]),
        st.lists(st.tuples(st.sampled_from(OPTION_NAMES), OPTION_VALUES).map("=".join), max_size=3),
    ).map(lambda t: t[0] + (":" + ",".join(t[1]) if t[1] else "")),
    st.text(max_size=20),
)


def run_cli_in(folder: Path, argv: list[str]) -> tuple[int, str]:
    """`scara-qp ARGV --out folder/out` in process, with stderr captured: (exit status, stderr)."""
    from scara_qp.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main([*argv, f"--out={folder / 'out'}"])
        except SystemExit as e:  # argparse's own usage errors
            rc = e.code
    return rc, err.getvalue()


def check_cli(argv: list[str]) -> None:
    with (
        tempfile.TemporaryDirectory() as tmp,
        mock.patch.dict(os.environ, {scenario.MEMORY_ENV: "2e-5"}),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore")  # e.g. the rnn's substep warning: allowed, not an error
        folder = Path(tmp)
        rc, err = run_cli_in(folder, argv)
        assert rc in (0, 2), (rc, err)
        assert "Traceback" not in err
        if rc == 2 and err.startswith("scara-qp: error: "):
            assert err.count("\n") == 1, err
        elif rc == 2:
            assert err.startswith("usage: "), err  # argparse
        assert {p.name for p in folder.iterdir()} <= {"out"}
        if (folder / "out").exists():
            assert rc == 0 and sorted(p.name for p in (folder / "out").iterdir()) == [
                "steps.csv",
                "summary.json",
                "trace.csv",
            ]


@settings(max_examples=60, deadline=None, database=None, derandomize=True)
@given(items=st.lists(SET_ITEMS, min_size=1, max_size=2))
def test_cli_set_strings_run_or_are_refused(items: list[str]) -> None:
    scene = "paper-encounter"
    check_cli(["run", scene, "--set=duration=0.01", *(f"--set={item}" for item in items)])


@settings(max_examples=60, deadline=None, database=None, derandomize=True)
@given(spec=SPECS)
def test_cli_backend_specs_run_or_are_refused(spec: str) -> None:
    check_cli(["run", "paper-encounter", "--set=duration=0.005", f"--backend={spec}"])

"""Tests of scenario loading and validation: presets, the TOML schema's errors, overrides, writing.

Expected values are computed here from the raw TOML tables with independent formulas (forward
kinematics, circle/line paths, annulus bounds), never with the package's own kinematics.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scara_qp import ConfigError, ScaraQPError
from scara_qp.model import scenario

PRESETS = scenario.preset_names()

# ---------------------------------------------------------------------------------------------
# Independent references and helpers
# ---------------------------------------------------------------------------------------------


def _fk(base, links, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base, elbow and end effector of one 2-link arm at q = (q1, q2)."""
    b = np.asarray(base, float)
    l1, l2 = links
    elbow = b + l1 * np.array([math.cos(q[0]), math.sin(q[0])])
    ee = elbow + l2 * np.array([math.cos(q[0] + q[1]), math.sin(q[0] + q[1])])
    return b, elbow, ee


def _path(spec: dict[str, Any], t: np.ndarray) -> np.ndarray:
    """r_d(t) (T, 2) of one trajectory table, written from the schema's definitions."""
    t = np.asarray(t, float)
    if spec["kind"] == "circle":
        sign = 1.0 if spec.get("direction", "ccw") == "ccw" else -1.0
        a = spec.get("phase", 0.0) + sign * 2 * np.pi * t / spec["period"]
        return np.asarray(spec["center"]) + spec["radius"] * np.stack([np.cos(a), np.sin(a)], -1)
    if spec["kind"] == "line":
        tau = np.mod(t / spec["period"], 1.0)
        tri = np.where(tau < 0.5, 2 * tau, 2 - 2 * tau)[:, None]
        start, end = np.asarray(spec["start"]), np.asarray(spec["end"])
        return start + (end - start) * tri
    return np.broadcast_to(np.asarray(spec["point"], float), (t.size, 2))


def _base_raw() -> dict[str, Any]:
    """A fresh raw table of the paper-free preset (3 robots, all valid)."""
    return scenario.read("paper-free")[0]


def _base_text() -> str:
    return scenario.to_toml(_base_raw())


def _inline(v: Any) -> str:
    """Any value as TOML inline text (tables as inline tables): for shapes to_toml cannot write."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_inline(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_inline(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return repr(v)


def _dump_inline(raw: dict[str, Any]) -> str:
    return "\n".join(f"{k} = {_inline(v)}" for k, v in raw.items()) + "\n"


def _set(*path: Any, value: Any) -> Callable[[dict], None]:
    def mutate(raw: dict) -> None:
        node = raw
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = value

    return mutate


def _del(*path: Any) -> Callable[[dict], None]:
    def mutate(raw: dict) -> None:
        node = raw
        for p in path[:-1]:
            node = node[p]
        del node[path[-1]]

    return mutate


def via_to_toml(*mutations: Callable[[dict], None]) -> Callable[[], str]:
    """The base raw table, mutated, written by scenario.to_toml (schema-shaped changes)."""

    def make() -> str:
        raw = _base_raw()
        for m in mutations:
            m(raw)
        return scenario.to_toml(raw)

    return make


def via_inline(*mutations: Callable[[dict], None]) -> Callable[[], str]:
    """The base raw table, mutated, written as inline tables (changes of shape)."""

    def make() -> str:
        raw = _base_raw()
        for m in mutations:
            m(raw)
        return _dump_inline(raw)

    return make


def via_text(old: str, new: str, count: int = 1) -> Callable[[], str]:
    """The base TOML text with `old` (which must occur) replaced by `new`."""

    def make() -> str:
        text = _base_text()
        assert old in text, f"test bug: {old!r} not in the base text"
        return text.replace(old, new, count)

    return make


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _load_error(path: Path | str, *args: Any, **kwargs: Any) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        scenario.load(str(path), *args, **kwargs)
    return info.value


# ---------------------------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------------------------


def test_preset_names_lists_both_shipped_presets() -> None:
    assert {"paper-free", "paper-encounter"} <= set(PRESETS)
    assert sorted(PRESETS) == PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_with_the_values_of_its_file(name: str) -> None:
    raw, src = scenario.read(name)
    assert src == f"preset {name}"
    sc = scenario.load(name)
    n = len(raw["robots"])
    assert sc.name == raw["name"] == name
    assert sc.n_robots == n
    assert sc.dt == raw["dt"] and sc.duration == raw["duration"]
    assert sc.n_steps == round(raw["duration"] / raw["dt"])
    assert sc.model == raw["safety"]["model"] and sc.d0 == raw["safety"]["d0"]
    assert sc.qdot_max.shape == (2 * n,) and sc.q0.shape == (n, 2)
    np.testing.assert_array_equal(sc.arms.bases, [r["base"] for r in raw["robots"]])
    np.testing.assert_array_equal(sc.arms.links, [r["links"] for r in raw["robots"]])
    # the package's trajectories agree with the schema's definition of each path
    t = np.linspace(0.0, raw["duration"], 57)
    r = sc.trajectories(t)[0]
    for i, robot in enumerate(raw["robots"]):
        np.testing.assert_allclose(r[:, i], _path(robot["trajectory"], t), atol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_trajectories_stay_in_the_reachable_annulus(name: str) -> None:
    raw = scenario.read(name)[0]
    t = np.linspace(0.0, raw["duration"], 20001)
    for i, robot in enumerate(raw["robots"]):
        l1, l2 = robot["links"]
        dist = np.linalg.norm(_path(robot["trajectory"], t) - robot["base"], axis=1)
        assert abs(l1 - l2) <= dist[0] <= l1 + l2, f"robots[{i}] starts unreachable"
        assert dist.min() >= abs(l1 - l2) and dist.max() <= l1 + l2, f"robots[{i}] leaves"


@pytest.mark.parametrize("name", PRESETS)
def test_preset_q0_from_ik_puts_end_effectors_on_the_start_of_the_path(name: str) -> None:
    raw = scenario.read(name)[0]
    sc = scenario.load(name)
    for i, robot in enumerate(raw["robots"]):
        assert "q0" not in robot  # so q0 is the IK solution
        ee = _fk(robot["base"], robot["links"], sc.q0[i])[2]
        np.testing.assert_allclose(ee, _path(robot["trajectory"], np.zeros(1))[0], atol=1e-9)
        sign = 1.0 if robot.get("elbow", "positive") == "positive" else -1.0
        assert sign * sc.q0[i, 1] >= 0.0, f"robots[{i}] on the wrong elbow branch"


@pytest.mark.parametrize("name", PRESETS)
def test_preset_starts_safe(name: str) -> None:
    sc = scenario.load(name)
    raw = sc.raw
    pts = [_fk(r["base"], r["links"], q) for r, q in zip(raw["robots"], sc.q0, strict=True)]
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = min(
                np.linalg.norm(pts[i][a] - pts[j][b])
                for a in range(3)
                for b in range(3)
                if (a, b) != (0, 0)
            )
            assert d >= sc.d0


def _assert_same_scenario(a: scenario.Scenario, b: scenario.Scenario) -> None:
    assert a.raw == b.raw
    for f in ("name", "description", "dt", "duration", "model", "d0", "gain", "link_radius"):
        assert getattr(a, f) == getattr(b, f), f
    for f in ("cull", "feedback_gain", "regularization"):
        assert getattr(a, f) == getattr(b, f), f
    np.testing.assert_array_equal(a.qdot_max, b.qdot_max)
    np.testing.assert_array_equal(a.q0, b.q0)
    np.testing.assert_array_equal(a.arms.bases, b.arms.bases)
    np.testing.assert_array_equal(a.arms.links, b.arms.links)
    for f in ("center", "radius", "omega", "phase", "sweep", "line_period"):
        np.testing.assert_array_equal(getattr(a.trajectories, f), getattr(b.trajectories, f))


@pytest.mark.parametrize("name", PRESETS)
def test_preset_to_toml_loads_back_to_an_equal_scenario(name: str, tmp_path: Path) -> None:
    sc = scenario.load(name)
    path = _write(tmp_path, sc.to_toml(), "copy.toml")
    back = scenario.load(str(path))
    _assert_same_scenario(sc, back)
    assert back.name == name  # the name is written, not taken from the file's stem


def test_to_toml_round_trip_keeps_q0_line_and_hold(tmp_path: Path) -> None:
    raw = _base_raw()
    raw["robots"][0]["q0"] = [0.25, -1.5]
    raw["robots"][1]["trajectory"] = {
        "kind": "line",
        "start": [-0.3, 0.2],
        "end": [-0.2, 0.3],
        "period": 4.0,
    }
    raw["robots"][2]["trajectory"] = {"kind": "hold", "point": [0.3, 0.25]}
    raw["control"]["qdot_max"] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    raw["safety"].update(model="capsules", link_radius=0.01, cull=False)
    sc = scenario.validate(raw, "mem")
    back = scenario.load(str(_write(tmp_path, sc.to_toml())))
    _assert_same_scenario(sc, back)
    np.testing.assert_array_equal(back.q0[0], [0.25, -1.5])


_TEXT = st.text(
    alphabet=st.characters(min_codepoint=32, max_codepoint=126) | st.sampled_from('\t\n"\\'),
    max_size=30,
)
_POS = st.floats(1e-6, 1e6, allow_nan=False)
_NONNEG = st.floats(0.0, 1e6, allow_nan=False)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    name=_TEXT,
    description=_TEXT,
    dt=st.floats(1e-6, 10.0, allow_nan=False),  # the base's duration is 10 s: at least a step
    d0=st.floats(1e-6, scenario.BOUND),
    gain=st.floats(1e-9, 0.999),  # times the largest gain allowed: min(RATE_BOUND, 2 / dt)
    link_radius=st.floats(0.0, scenario.BOUND),
    feedback_gain=st.floats(0.0, 0.999),
    regularization=_NONNEG,
    qdot=st.one_of(
        _POS, st.lists(_POS, min_size=2, max_size=2), st.lists(_POS, min_size=6, max_size=6)
    ),
    q0=st.lists(st.floats(-10, 10), min_size=2, max_size=2),
)
def test_to_toml_round_trips_arbitrary_valid_values(
    tmp_path: Path,
    name,
    description,
    dt,
    d0,
    gain,
    link_radius,
    feedback_gain,
    regularization,
    qdot,
    q0,
) -> None:
    raw = _base_raw()
    raw.update(name=name, description=description, dt=dt)
    top_gain = min(scenario.RATE_BOUND, 2.0 / dt)
    gain, feedback_gain = gain * top_gain, feedback_gain * top_gain
    raw["safety"].update(d0=d0, gain=gain, link_radius=link_radius, allow_unsafe_start=True)
    raw["control"] = {
        "feedback_gain": feedback_gain,
        "regularization": regularization,
        "qdot_max": qdot,
    }
    raw["robots"][1]["q0"] = q0
    sc = scenario.validate(raw, "mem")
    assert (sc.name, sc.description, sc.dt, sc.d0, sc.gain) == (name, description, dt, d0, gain)
    back = scenario.load(str(_write(tmp_path, sc.to_toml())))
    _assert_same_scenario(sc, back)


@pytest.mark.parametrize("ctrl", ["\r", "\x01", "\x7f", "\b"])
def test_to_toml_round_trips_control_characters(ctrl: str, tmp_path: Path) -> None:
    raw = _base_raw()
    raw["description"] = f"line one{ctrl}line two"
    sc = scenario.validate(raw, "mem")
    back = scenario.load(str(_write(tmp_path, sc.to_toml())))
    assert back.description == sc.description


def test_name_defaults_to_the_file_stem(tmp_path: Path) -> None:
    raw = _base_raw()
    del raw["name"]
    sc = scenario.load(str(_write(tmp_path, scenario.to_toml(raw), "my-scene.toml")))
    assert sc.name == "my-scene"


def test_defaults_are_filled_in() -> None:
    raw = _base_raw()
    raw["safety"] = {"d0": 0.03}
    del raw["control"], raw["description"]
    for r in raw["robots"]:
        del r["elbow"]
        r["trajectory"] = {
            "kind": "circle",
            "center": r["trajectory"]["center"],
            "radius": 0.08,
            "period": 5.0,
        }
    sc = scenario.validate(raw, "mem")
    assert sc.raw["safety"] == {
        "model": "points",
        "d0": 0.03,
        "gain": 10.0,
        "link_radius": 0.0,
        "allow_unsafe_start": False,
        "cull": True,
    }
    assert sc.raw["control"] == {"feedback_gain": 5.0, "regularization": 1e-3, "qdot_max": 3.0}
    assert sc.description == ""
    assert all(r["elbow"] == "positive" for r in sc.raw["robots"])
    traj = sc.raw["robots"][0]["trajectory"]
    assert traj["phase"] == 0.0 and traj["direction"] == "ccw"
    assert all(q[1] >= 0 for q in sc.q0)


def test_an_explicit_q0_replaces_the_ik_start() -> None:
    raw = _base_raw()
    raw["robots"][2]["q0"] = [3.0, -1.0]
    sc = scenario.validate(raw, "mem")
    ik = scenario.load("paper-free").q0
    np.testing.assert_array_equal(sc.q0[2], [3.0, -1.0])
    np.testing.assert_array_equal(sc.q0[:2], ik[:2])


# ---------------------------------------------------------------------------------------------
# Bad inputs: each one a TOML file; the error names the file, the field and what is allowed
# ---------------------------------------------------------------------------------------------

_ALL_TOP = "allowed keys: name, description, dt, duration, safety, control, robots"
_CIRCLE_KEYS = "allowed keys: kind, center, radius, period, phase, direction"
_OUT = "leaves the reachable annulus"

# (id, make TOML text, field, fragments the message must contain)
BAD: list[tuple[str, Callable[[], str], str, tuple[str, ...]]] = [
    # unknown keys
    (
        "unknown-top",
        via_text("dt = ", 'colour = "red"\ndt = '),
        "colour",
        ("unknown key", _ALL_TOP),
    ),
    (
        "unknown-top-table",
        via_text("[safety]", "[solver]\nname = 1\n\n[safety]"),
        "solver",
        ("unknown key", _ALL_TOP),
    ),
    (
        "unknown-safety",
        via_text("[safety]\n", "[safety]\nd1 = 0.1\n"),
        "safety.d1",
        ("unknown key; allowed keys: model, d0, gain, link_radius, allow_unsafe_start, cull",),
    ),
    (
        "unknown-control",
        via_text("[control]\n", "[control]\ngain = 1.0\n"),
        "control.gain",
        ("unknown key; allowed keys: feedback_gain, regularization, qdot_max",),
    ),
    (
        "unknown-robot",
        via_to_toml(_set("robots", 2, "mass", value=1.5)),
        "robots[2].mass",
        ("unknown key; allowed keys: base, links, q0, elbow, trajectory",),
    ),
    (
        "unknown-trajectory",
        via_text('kind = "circle"\n', 'kind = "circle"\nspeed = 2.0\n'),
        "robots[0].trajectory.speed",
        ("unknown key", _CIRCLE_KEYS),
    ),
    (
        "circle-key-in-line",
        via_to_toml(
            _set(
                "robots",
                1,
                "trajectory",
                value={
                    "kind": "line",
                    "start": [-0.3, 0.2],
                    "end": [-0.2, 0.3],
                    "period": 2.0,
                    "radius": 0.1,
                },
            )
        ),
        "robots[1].trajectory.radius",
        ("unknown key; allowed keys: kind, start, end, period",),
    ),
    # missing fields
    ("missing-dt", via_to_toml(_del("dt")), "dt", ("missing required field",)),
    ("missing-duration", via_to_toml(_del("duration")), "duration", ("missing required field",)),
    ("missing-safety", via_inline(_del("safety")), "safety", ("missing required field",)),
    ("missing-d0", via_to_toml(_del("safety", "d0")), "safety.d0", ("missing required field",)),
    ("missing-robots", via_inline(_del("robots")), "robots", ("missing required field",)),
    (
        "missing-base",
        via_to_toml(_del("robots", 1, "base")),
        "robots[1].base",
        ("missing required field",),
    ),
    (
        "missing-links",
        via_to_toml(_del("robots", 0, "links")),
        "robots[0].links",
        ("missing required field",),
    ),
    (
        "missing-trajectory",
        via_inline(_del("robots", 2, "trajectory")),
        "robots[2].trajectory",
        ("missing required field",),
    ),
    (
        "missing-radius",
        via_to_toml(_del("robots", 1, "trajectory", "radius")),
        "robots[1].trajectory.radius",
        ("missing required field",),
    ),
    (
        "missing-kind",
        via_to_toml(_del("robots", 0, "trajectory", "kind")),
        "robots[0].trajectory.kind",
        ("must be one of circle, line, hold",),
    ),
    (
        "missing-line-end",
        via_to_toml(
            _set(
                "robots",
                0,
                "trajectory",
                value={"kind": "line", "start": [0.0, 0.35], "period": 2.0},
            )
        ),
        "robots[0].trajectory.end",
        ("missing required field",),
    ),
    # wrong types
    ("dt-string", via_to_toml(_set("dt", value="0.001")), "dt", ("must be a number", "'0.001'")),
    (
        "d0-bool",
        via_to_toml(_set("safety", "d0", value=True)),
        "safety.d0",
        ("must be a number", "True"),
    ),
    (
        "base-3",
        via_to_toml(_set("robots", 0, "base", value=[0.0, 0.75, 0.0])),
        "robots[0].base",
        ("must be a list of 2 numbers",),
    ),
    (
        "base-table",
        via_text("base = [0.0, 0.75]", "base = {x = 0.0, y = 0.75}"),
        "robots[0].base",
        ("must be a list of 2 numbers",),
    ),
    (
        "links-number",
        via_to_toml(_set("robots", 1, "links", value=0.55)),
        "robots[1].links",
        ("must be a list of 2 numbers",),
    ),
    (
        "center-string-item",
        via_to_toml(_set("robots", 0, "trajectory", "center", value=["a", 0])),
        "robots[0].trajectory.center[0]",
        ("must be a number",),
    ),
    (
        "qdot-string",
        via_to_toml(_set("control", "qdot_max", value="fast")),
        "control.qdot_max",
        ("must be a number",),
    ),
    (
        "cull-int",
        via_to_toml(_set("safety", "cull", value=1)),
        "safety.cull",
        ("must be true or false",),
    ),
    (
        "unsafe-string",
        via_to_toml(_set("safety", "allow_unsafe_start", value="yes")),
        "safety.allow_unsafe_start",
        ("must be true or false",),
    ),
    ("name-number", via_to_toml(_set("name", value=5)), "name", ("must be a string",)),
    (
        "robots-table",
        via_inline(lambda raw: raw.update(robots=raw["robots"][0])),
        "robots",
        ("must be a non-empty array of tables",),
    ),
    (
        "robots-empty",
        via_inline(_set("robots", value=[])),
        "robots",
        ("must be a non-empty array of tables",),
    ),
    ("robot-number", via_inline(_set("robots", 1, value=7)), "robots[1]", ("must be a table",)),
    ("safety-number", via_inline(_set("safety", value=3)), "safety", ("must be a table",)),
    (
        "trajectory-string",
        via_inline(_set("robots", 2, "trajectory", value="circle")),
        "robots[2].trajectory",
        ("must be a table",),
    ),
    # non-positive numbers
    ("dt-zero", via_to_toml(_set("dt", value=0.0)), "dt", ("must be > 0",)),
    ("duration-negative", via_to_toml(_set("duration", value=-1)), "duration", ("must be > 0",)),
    ("d0-zero", via_to_toml(_set("safety", "d0", value=0)), "safety.d0", ("must be > 0",)),
    ("gain-zero", via_to_toml(_set("safety", "gain", value=0.0)), "safety.gain", ("must be > 0",)),
    (
        "link-radius-negative",
        via_to_toml(_set("safety", "link_radius", value=-0.01)),
        "safety.link_radius",
        ("must be >= 0",),
    ),
    (
        "feedback-negative",
        via_to_toml(_set("control", "feedback_gain", value=-1.0)),
        "control.feedback_gain",
        ("must be >= 0",),
    ),
    (
        "qdot-zero",
        via_to_toml(_set("control", "qdot_max", value=0.0)),
        "control.qdot_max",
        ("must be > 0",),
    ),
    (
        "qdot-item-negative",
        via_to_toml(_set("control", "qdot_max", value=[3.0, -1.0])),
        "control.qdot_max[1]",
        ("must be > 0",),
    ),
    (
        "link-zero",
        via_to_toml(_set("robots", 1, "links", value=[0.3, 0.0])),
        "robots[1].links[1]",
        ("must be > 0",),
    ),
    (
        "radius-negative",
        via_to_toml(_set("robots", 1, "trajectory", "radius", value=-0.08)),
        "robots[1].trajectory.radius",
        ("must be > 0",),
    ),
    (
        "period-zero",
        via_to_toml(_set("robots", 2, "trajectory", "period", value=0.0)),
        "robots[2].trajectory.period",
        ("must be > 0",),
    ),
    (
        "line-period-negative",
        via_to_toml(
            _set(
                "robots",
                0,
                "trajectory",
                value={"kind": "line", "start": [0.0, 0.35], "end": [0.1, 0.35], "period": -2.0},
            )
        ),
        "robots[0].trajectory.period",
        ("must be > 0",),
    ),
    # nan and inf (TOML literals)
    ("dt-nan", via_text("dt = 0.001", "dt = nan"), "dt", ("must be finite",)),
    (
        "duration-inf",
        via_text("duration = 10.0", "duration = inf"),
        "duration",
        ("must be finite",),
    ),
    ("d0-minus-inf", via_text("\nd0 = 0.03\n", "\nd0 = -inf\n"), "safety.d0", ("must be finite",)),
    (
        "base-nan",
        via_to_toml(_set("robots", 0, "base", value=[float("nan"), 0.75])),
        "robots[0].base[0]",
        ("must be finite",),
    ),
    (
        "q0-inf",
        via_to_toml(_set("robots", 0, "q0", value=[0.0, float("inf")])),
        "robots[0].q0[1]",
        ("must be finite",),
    ),
    (
        "phase-nan",
        via_to_toml(_set("robots", 1, "trajectory", "phase", value=float("nan"))),
        "robots[1].trajectory.phase",
        ("must be finite",),
    ),
    (
        "qdot-item-inf",
        via_text("qdot_max = 3.0", "qdot_max = [3.0, +inf]"),
        "control.qdot_max[1]",
        ("must be finite",),
    ),
    # unknown choices
    (
        "model",
        via_to_toml(_set("safety", "model", value="spheres")),
        "safety.model",
        ("must be one of points, closest, capsules", "'spheres'"),
    ),
    (
        "kind",
        via_to_toml(_set("robots", 0, "trajectory", "kind", value="spiral")),
        "robots[0].trajectory.kind",
        ("must be one of circle, line, hold", "'spiral'"),
    ),
    (
        "direction",
        via_to_toml(_set("robots", 1, "trajectory", "direction", value="clockwise")),
        "robots[1].trajectory.direction",
        ("must be one of ccw, cw", "'clockwise'"),
    ),
    (
        "elbow",
        via_to_toml(_set("robots", 2, "elbow", value="up")),
        "robots[2].elbow",
        ("must be one of positive, negative", "'up'"),
    ),
    # geometry
    (
        "circle-out-of-reach",
        via_to_toml(_set("robots", 1, "trajectory", "center", value=[0.02, 0])),
        "robots[1].trajectory",
        (_OUT, "[0.05, 0.55] m of robots[1]", "t = "),
    ),
    (
        "hold-inside-inner-radius",
        via_to_toml(_set("robots", 0, "trajectory", value={"kind": "hold", "point": [0.01, 0.75]})),
        "robots[0].trajectory",
        (_OUT, "robots[0] at t = 0 s"),
    ),
    (
        "line-out-of-reach",
        via_to_toml(
            _set(
                "robots",
                2,
                "trajectory",
                value={"kind": "line", "start": [0.33, 0.25], "end": [0.33, 0.65], "period": 4.0},
            )
        ),
        "robots[2].trajectory",
        (_OUT, "robots[2] at t = "),
    ),
    (
        "duplicate-base",
        via_to_toml(_set("robots", 2, "base", value=[-0.48, 0.0])),
        "robots[2].base",
        ("duplicates the base of robots[1]",),
    ),
    (
        "unsafe-start",
        via_to_toml(_set("safety", "d0", value=0.5)),
        "robots",
        ("robots[0] and robots[2]", "closer than safety.d0 = 0.5 m", "allow_unsafe_start = true"),
    ),
    (
        "qdot-4-of-6",
        via_to_toml(_set("control", "qdot_max", value=[1.0, 2.0, 3.0, 4.0])),
        "control.qdot_max",
        ("6 numbers (per joint of each robot)", "got 4 numbers"),
    ),
    (
        "qdot-empty",
        via_to_toml(_set("control", "qdot_max", value=[])),
        "control.qdot_max",
        ("non-empty list",),
    ),
    # TOML syntax
    (
        "syntax-unclosed-list",
        via_text("base = [0.0, 0.75]", "base = [0.0, 0.75"),
        "",
        ("TOML syntax error",),
    ),
    (
        "syntax-duplicate-key",
        via_text("dt = 0.001", "dt = 0.001\ndt = 0.002"),
        "",
        ("TOML syntax error",),
    ),
    (
        "syntax-bare-string",
        via_text('model = "points"', "model = points"),
        "",
        ("TOML syntax error",),
    ),
]


def test_bad_cases_are_distinct_and_many() -> None:
    ids = [c[0] for c in BAD]
    assert len(set(ids)) == len(ids) >= 30
    assert len({c[1]() for c in BAD}) == len(BAD)  # every case writes a different file


@pytest.mark.parametrize("make", [via_to_toml(), via_inline()], ids=["to_toml", "inline"])
def test_unmutated_base_loads_through_each_writer(make: Callable[[], str], tmp_path: Path) -> None:
    base = scenario.load("paper-free")
    _assert_same_scenario(base, scenario.load(str(_write(tmp_path, make()))))


@pytest.mark.parametrize(
    ("make", "field", "fragments"), [c[1:] for c in BAD], ids=[c[0] for c in BAD]
)
def test_bad_input_raises_config_error_naming_file_field_and_rule(
    make: Callable[[], str], field: str, fragments: tuple[str, ...], tmp_path: Path
) -> None:
    path = _write(tmp_path, make())
    err = _load_error(path)
    msg = str(err)
    assert isinstance(err, ScaraQPError)
    assert err.source == str(path)
    assert err.field == field
    prefix = f"{path}: {field}: " if field else f"{path}: "
    assert msg.startswith(prefix), msg
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"


def test_huge_integer_is_a_config_error(tmp_path: Path) -> None:
    path = _write(tmp_path, _base_text().replace("duration = 10.0", "duration = 1" + "0" * 400))
    err = _load_error(path)
    assert err.field == "duration"


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    err = _load_error(path)
    assert str(err).startswith(str(path)) and "no such scenario file" in str(err)


def test_a_directory_is_not_a_scenario_file(tmp_path: Path) -> None:
    err = _load_error(tmp_path)
    assert str(err) == f"{tmp_path}: is a folder, not a scenario file"


def test_unknown_preset_lists_the_presets() -> None:
    err = _load_error("paper-fre")
    msg = str(err)
    assert msg.startswith("paper-fre: ")
    assert "presets: " + ", ".join(PRESETS) in msg


# ---------------------------------------------------------------------------------------------
# Reachability and start safety messages
# ---------------------------------------------------------------------------------------------


def test_unreachable_message_names_the_robot_and_the_exit_time(tmp_path: Path) -> None:
    # robots[1] (base [-0.48, 0], reach 0.55) circles [0.02, 0] with radius 0.08 starting at its
    # far side (phase pi), so it first leaves when cos(angle) > (R^2 - D^2 - rho^2) / (2 D rho)
    raw = _base_raw()
    raw["robots"][1]["trajectory"].update(center=[0.02, 0.0], phase=math.pi)
    err = _load_error(_write(tmp_path, scenario.to_toml(raw)))
    msg = str(err)
    assert err.field == "robots[1].trajectory" and "of robots[1] at t = " in msg
    reach, dist, rho, omega = 0.55, 0.5, 0.08, 2 * math.pi / 5.0
    t_exit = (math.pi - math.acos((reach**2 - dist**2 - rho**2) / (2 * dist * rho))) / omega
    t_msg = float(re.search(r"at t = ([-+0-9.e]+) s", msg).group(1))
    assert t_exit - 1e-3 <= t_msg <= t_exit + 5e-3, (t_msg, t_exit)
    d_msg = float(re.search(r"distance from base ([-+0-9.e]+) m", msg).group(1))
    assert reach - 1e-3 <= d_msg <= dist + rho + 1e-3  # printed to 4 digits


def test_the_reachable_check_covers_the_whole_duration_not_just_t0(tmp_path: Path) -> None:
    # the line starts reachable and reaches 0.6 m from its base only at t = period / 2 = 2 s
    raw = _base_raw()
    raw["robots"][2]["trajectory"] = {
        "kind": "line",
        "start": [0.33, 0.25],
        "end": [0.48, 0.6],
        "period": 4.0,
    }
    ok = dict(raw, duration=0.5)  # never gets far enough within 0.5 s: dist(0.5 s) < 0.55
    assert scenario.validate(ok, "mem").duration == 0.5
    err = _load_error(_write(tmp_path, scenario.to_toml(raw)))
    t_msg = float(re.search(r"at t = ([-+0-9.e]+) s", str(err)).group(1))
    # leaves when the distance from the base passes 0.55 m (solved on a fine grid here)
    t = np.linspace(0, 2, 200001)
    d = np.linalg.norm(_path(raw["robots"][2]["trajectory"], t) - [0.48, 0.0], axis=1)
    assert abs(t_msg - t[np.argmax(d > 0.55)]) < 5e-3


def test_reachability_of_a_fast_circle_next_to_a_slow_one() -> None:
    # robots[1]'s circle pokes 0.1 mm outside its reach around angle 0; with duration and the
    # slow period 1000 s the grid step is 0.25 s = pi/10 rad of robots[1]'s 5 s circle, and the
    # phase pi/20 puts angle 0 exactly between two samples.
    raw = {
        "dt": 0.001,
        "duration": 1000.0,
        "safety": {"d0": 0.03},
        "robots": [
            {
                "base": [0.0, 0.0],
                "links": [0.3, 0.25],
                "trajectory": {
                    "kind": "circle",
                    "center": [0.3, 0.0],
                    "radius": 0.05,
                    "period": 1000.0,
                },
            },
            {
                "base": [3.0, 0.0],
                "links": [0.3, 0.25],
                "trajectory": {
                    "kind": "circle",
                    "center": [3.0 + 0.4701, 0.0],
                    "radius": 0.08,
                    "period": 5.0,
                    "phase": math.pi / 20,
                },
            },
        ],
    }
    far = np.linalg.norm(
        _path(raw["robots"][1]["trajectory"], np.linspace(0, 5, 50001)) - [3.0, 0.0], axis=1
    ).max()
    assert far > 0.55  # the path really leaves the annulus
    with pytest.raises(ConfigError, match=r"robots\[1\] at t = "):
        scenario.validate(raw, "mem")


def _unsafe_raw(model: str) -> dict[str, Any]:
    """robots[1] and robots[2] hold their end effectors 0.01 m apart (d0 = 0.03)."""
    raw = _base_raw()
    raw["safety"]["model"] = model
    raw["robots"][1]["trajectory"] = {"kind": "hold", "point": [0.0, 0.2]}
    raw["robots"][2]["trajectory"] = {"kind": "hold", "point": [0.01, 0.2]}
    return raw


@pytest.mark.parametrize("model", scenario.MODELS)
def test_unsafe_start_names_both_robots_and_d0(model: str, tmp_path: Path) -> None:
    raw = _unsafe_raw(model)
    err = _load_error(_write(tmp_path, scenario.to_toml(raw)))
    msg = str(err)
    assert err.field == "robots"
    assert "robots[1] and robots[2]" in msg and "safety.d0 = 0.03 m" in msg
    assert f"({model} model)" in msg and "allow_unsafe_start = true" in msg
    if model != "capsules":
        sc = scenario.validate(dict(raw, safety=dict(raw["safety"], allow_unsafe_start=True)), "m")
        p1 = _fk([-0.48, 0.0], [0.3, 0.25], sc.q0[1])
        p2 = _fk([0.48, 0.0], [0.3, 0.25], sc.q0[2])
        d = min(np.linalg.norm(p1[a] - p2[b]) for a in range(3) for b in range(3) if a or b)
        d_msg = float(re.search(r"start ([-+0-9.e]+) m apart", msg).group(1))
        assert d_msg == pytest.approx(d, rel=1e-3) and d == pytest.approx(0.01, abs=1e-9)


@pytest.mark.parametrize("model", scenario.MODELS)
def test_allow_unsafe_start_lets_it_load(model: str, tmp_path: Path) -> None:
    raw = _unsafe_raw(model)
    raw["safety"]["allow_unsafe_start"] = True
    sc = scenario.load(str(_write(tmp_path, scenario.to_toml(raw))))
    assert sc.model == model and sc.raw["safety"]["allow_unsafe_start"] is True
    np.testing.assert_allclose(_fk([0.48, 0.0], [0.3, 0.25], sc.q0[2])[2], [0.01, 0.2], atol=1e-9)


def test_capsule_radius_makes_a_start_unsafe() -> None:
    # the preset starts >= 0.197 m apart at the critical points; fat capsules close that gap
    raw = _base_raw()
    raw["safety"].update(model="capsules", link_radius=0.0)
    assert scenario.validate(copy.deepcopy(raw), "mem").link_radius == 0.0
    raw["safety"]["link_radius"] = 0.2
    with pytest.raises(ConfigError, match=r"robots\[\d\] and robots\[\d\] start -?[0-9.]+ m"):
        scenario.validate(raw, "mem")


# ---------------------------------------------------------------------------------------------
# Overrides
# ---------------------------------------------------------------------------------------------


def test_overrides_change_exactly_the_named_fields() -> None:
    base = scenario.load("paper-free")
    sc = scenario.load("paper-free", ["safety.d0=0.05", "duration=2"])
    assert sc.d0 == 0.05 and sc.duration == 2.0 and sc.n_steps == 2000
    expect = copy.deepcopy(base.raw)
    expect["safety"]["d0"] = 0.05
    expect["duration"] = 2.0
    assert sc.raw == expect
    np.testing.assert_array_equal(sc.q0, base.q0)
    assert scenario.load("paper-free").raw == base.raw  # the preset itself is untouched


def test_override_sets_a_robot_q0() -> None:
    base = scenario.load("paper-free")
    sc = scenario.load("paper-free", ["robots.0.q0=[0.1, 0.2]"])
    np.testing.assert_array_equal(sc.q0[0], [0.1, 0.2])
    np.testing.assert_array_equal(sc.q0[1:], base.q0[1:])
    assert sc.raw["robots"][0]["q0"] == [0.1, 0.2]


def test_override_with_spaces_and_nested_trajectory_field() -> None:
    sc = scenario.load("paper-free", [" robots.1.trajectory.radius = 0.05 "])
    assert sc.raw["robots"][1]["trajectory"]["radius"] == 0.05
    assert sc.trajectories.radius[1] == 0.05


def test_override_with_a_string_value_needs_no_quotes() -> None:
    assert scenario.load("paper-free", ["safety.model=capsules"]).model == "capsules"
    assert scenario.load("paper-free", ["name=my run"]).name == "my run"


def test_overrides_do_not_modify_the_input_table() -> None:
    raw = _base_raw()
    out = scenario.apply_overrides(raw, ["safety.d0=0.5", "robots.1.elbow=negative"])
    assert raw == _base_raw()
    assert out["safety"]["d0"] == 0.5 and out["robots"][1]["elbow"] == "negative"


@pytest.mark.parametrize(
    ("item", "fragment"),
    [
        ("safety.d0", "must look like section.key=value"),
        ("=0.05", "must look like section.key=value"),
        ("robots.3.q0=[0, 0]", "robots.3: no such robot index"),
        ("robots.x.q0=[0, 0]", "robots.x: no such robot index"),
        ("robots.-1.q0=[0, 0]", "no such robot index"),
        ("robots.0=1", "cannot replace a whole robot"),
        ("safety.d0.x=1", "safety.d0 is not a table"),
    ],
)
def test_bad_override_is_a_config_error(item: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        scenario.load("paper-free", [item])
    assert info.value.source == "--set" and info.value.field == item
    assert str(info.value).startswith(f"--set: {item}: ") and fragment in str(info.value)


@pytest.mark.parametrize(
    ("item", "field", "fragment"),
    [
        ("safety.d1=1", "safety.d1", "unknown key"),
        ("safety.d0=-1", "safety.d0", "must be > 0"),
        ("control.qdot_max=[1, 2, 3]", "control.qdot_max", "got 3 numbers"),
        ("robots.2.base=[-0.48, 0.0]", "robots[2].base", "duplicates the base of robots[1]"),
    ],
)
def test_override_that_makes_the_scenario_invalid(item: str, field: str, fragment: str) -> None:
    """The error is blamed on the --set item that made the field invalid, not on the file."""
    with pytest.raises(ConfigError) as info:
        scenario.load("paper-free", ["duration=1", item])
    assert info.value.source == f"--set {item}" and info.value.field == field
    assert fragment in str(info.value)


def test_an_error_the_overrides_did_not_cause_is_blamed_on_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path, scenario.load("paper-free").to_toml().replace("d0 = 0.03", "d0 = -1"))
    with pytest.raises(ConfigError) as info:
        scenario.load(str(path), ["duration=1", "safety.gain=2"])
    assert info.value.source == str(path) and info.value.field == "safety.d0"


@pytest.mark.parametrize("model", scenario.MODELS)
def test_model_argument_overrides_safety_model(model: str) -> None:
    sc = scenario.load("paper-encounter", ["safety.model=points"], model=model)
    assert sc.model == model and sc.raw["safety"]["model"] == model


def test_unknown_model_argument_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"safety\.model: must be one of points, closest, caps"):
        scenario.load("paper-free", model="spheres")


# ---------------------------------------------------------------------------------------------
# qdot_max forms
# ---------------------------------------------------------------------------------------------


def _with_qdot(n: int, value: Any) -> dict[str, Any]:
    raw = _base_raw()
    raw["robots"] = raw["robots"][:n]
    raw["control"]["qdot_max"] = value
    return raw


@pytest.mark.parametrize("n", [1, 2, 3])
def test_qdot_max_number_two_and_per_joint_forms(n: int, tmp_path: Path) -> None:
    def load(value: Any) -> np.ndarray:
        text = scenario.to_toml(_with_qdot(n, value))
        return scenario.load(str(_write(tmp_path, text))).qdot_max

    np.testing.assert_array_equal(load(2.5), np.full(2 * n, 2.5))
    np.testing.assert_array_equal(load(4), np.full(2 * n, 4.0))
    np.testing.assert_array_equal(load([1.0, 2.0]), [1.0, 2.0] * n)
    per_joint = [0.5 + k for k in range(2 * n)]
    np.testing.assert_array_equal(load(per_joint), per_joint)
    assert load(per_joint).shape == (2 * n,)


@pytest.mark.parametrize(("n", "size"), [(3, 5), (3, 3), (3, 4), (3, 7), (2, 3), (2, 6), (1, 3)])
def test_qdot_max_wrong_length_names_control_qdot_max(n: int, size: int, tmp_path: Path) -> None:
    path = _write(tmp_path, scenario.to_toml(_with_qdot(n, [1.0] * size)))
    err = _load_error(path)
    assert err.field == "control.qdot_max"
    msg = str(err)
    assert msg.startswith(f"{path}: control.qdot_max: ")
    assert f"{2 * n} numbers (per joint of each robot)" in msg and f"got {size} numbers" in msg


def test_a_set_value_is_read_whole_or_refused() -> None:
    """TOML would stop at a newline: 'duration=1<newline>safety.d0=0.5' must not set duration
    alone and drop the rest; a string with a newline stays whole."""
    with pytest.raises(ConfigError, match="one TOML value"):
        scenario.parse_override("duration=1\nsafety.d0=0.5")
    assert scenario.parse_override("name=two\nlines") == (["name"], "two\nlines")
    assert scenario.parse_override("duration=1 # a comment") == (["duration"], 1)


def test_integers_python_will_not_read_are_user_errors(tmp_path: Path) -> None:
    """An integer of 5000 digits in --set or a scenario file: a ConfigError that says so (int()
    of it raises ValueError inside tomllib); as a family's N, no family's name."""
    huge = "1" * 5000
    with pytest.raises(ConfigError, match="more than 4300 digits"):
        scenario.load("paper-free", [f"duration={huge}"])
    path = tmp_path / "big.toml"
    text = scenario.load("paper-free").to_toml()
    path.write_text(text.replace("duration = 10.0", f"duration = {huge}"))
    with pytest.raises(ConfigError, match="more than 4300 digits"):
        scenario.load(str(path))
    with pytest.raises(ConfigError, match="not a scenario file"):  # N of 19+ digits: no family
        scenario.load(f"random-{huge}")


@pytest.mark.parametrize("name", ["line-٣", "grid-٤", "random-٣:seed=1", "random-3:seed=١"])
def test_family_names_take_ascii_digits_only(name: str) -> None:
    """int() reads Arabic-Indic digits, a regex's \\d matches them: 'line-٣' ran as line-3."""
    with pytest.raises(ConfigError, match="not a scenario file"):
        scenario.read(name)


def test_one_family_scenario_has_one_spelling() -> None:
    """random-05:seed=03, random-5:seed=3 (and random-5, random-5:seed=0) are one scenario: the
    registry spells each the one way its generator names it."""
    from scara_qp.model.families import canonical

    assert canonical("random-05:seed=03") == canonical("random-5:seed=3") == "random-5:seed=3"
    assert canonical("random-5") == "random-5:seed=0" == scenario.load("random-5").name
    assert canonical("line-007") == "line-7" and canonical("grid-04") == "grid-4"
    assert canonical("paper-free") == "paper-free"

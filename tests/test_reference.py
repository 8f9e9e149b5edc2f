"""The optimality error is never measured against the solver under test: the reference solve
skips the package that solves for the backend (DAQP's answers against quadprog's, ...)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from conftest import contact_qps

import scara_qp.backends.reference as reference
from scara_qp import load
from scara_qp.backends import make_backend

sim = importlib.import_module(
    "scara_qp.simulation.simulate"
)  # the module; scara_qp.simulation.simulate is the function


@pytest.mark.parametrize(
    "spec, package",
    [("daqp", "daqp"), ("qpsolvers-naive", "daqp"), ("qpsolvers:daqp", "daqp"),
     ("quadprog", "quadprog"), ("clarabel", "clarabel"), ("rnn", None)],
)  # fmt: skip
def test_each_backend_names_the_package_that_solves_it(spec: str, package) -> None:
    assert make_backend(spec).solver_package == package


def test_the_avoided_reference_is_never_called_and_the_others_agree(monkeypatch) -> None:
    calls: list[str] = []
    for name, fn in list(reference.REFERENCES.items()):

        def spy(qp, fn=fn, name=name):
            calls.append(name)
            return fn(qp)

        monkeypatch.setitem(reference.REFERENCES, name, spy)
    for qp in contact_qps("points", count=6, seed=5):
        for avoid in ("daqp", "quadprog", "clarabel"):
            calls.clear()
            sol = reference.reference_solve(qp, avoid)
            assert avoid not in calls and sol.status == "solved"
            np.testing.assert_allclose(sol.x, reference.reference_solve(qp).x, atol=1e-7)


def test_daqps_optimality_error_comes_from_another_solver(monkeypatch) -> None:
    used: list[str | None] = []
    real = reference.reference_solve

    def record(qp, avoid=None):
        used.append(avoid)
        return real(qp, avoid)

    monkeypatch.setattr(sim, "reference_solve", record)
    trace = sim.simulate(
        load("paper-encounter", ["duration=0.05"]), make_backend("daqp"), reference=True
    )
    assert set(used) == {"daqp"} and np.isfinite(trace.opt_error).all()
    assert trace.opt_error.max() < 1e-8  # DAQP against quadprog: two exact solvers agree


CORE_ONLY = """
import importlib.util, json
from importlib import metadata
assert importlib.util.find_spec("quadprog") is None
try:
    metadata.version("quadprog")
    raise SystemExit("quadprog's metadata is visible")
except metadata.PackageNotFoundError:
    pass
from scara_qp.backends import make_backend
from scara_qp.model.scenario import load
from scara_qp.simulation.simulate import simulate
out = {}
for name, model in (("paper-encounter", "points"), ("grid-4", "capsules")):
    sc = load(name, ["duration=3"], model)
    trace = simulate(sc, make_backend("daqp"), reference=True)
    out[name] = [float(trace.opt_error.max()), sorted(set(trace.reference_by))]
print(json.dumps(out))
"""


def test_a_core_only_install_still_gives_daqp_an_exact_reference(tmp_path) -> None:
    """Without quadprog, DAQP's reference is Clarabel polished on its active set: DAQP's
    optimality error stays under 1e-12 through both encounters (3 s of paper-encounter, points;
    3 s of grid-4, capsules). The core-only environment is this venv's site-packages less
    quadprog (its package and its metadata), as links in a folder that a `python -S` (no site,
    no .pth files) puts on sys.path: what `pip install .` without extras has, without
    installing anything."""
    import json
    import subprocess
    import sys
    import sysconfig
    from pathlib import Path

    site = Path(sysconfig.get_paths()["purelib"])
    farm = tmp_path / "site"
    farm.mkdir()
    for entry in site.iterdir():
        if not entry.name.lower().startswith("quadprog") and entry.suffix != ".pth":
            (farm / entry.name).symlink_to(entry)
    root = Path(__file__).resolve().parents[1]
    prelude = f"import sys; sys.path[:0] = [{str(root)!r}, {str(farm)!r}]\n"
    done = subprocess.run(
        [sys.executable, "-S", "-c", prelude + CORE_ONLY],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    for name, (worst, by) in result.items():
        assert worst < 1e-12, (name, worst, by)
        assert "clarabel+polish" in by and "quadprog" not in by, (name, by)


def test_the_polish_makes_clarabels_answer_exact(model: str) -> None:
    """reference.polish on Clarabel's answers agrees with quadprog's (another exact method)
    to 1e-12, where Clarabel alone is off by more; each answer names its solver."""
    pytest.importorskip("quadprog")
    from scara_qp.backends.quadprog import Quadprog

    raw, polished = [], []
    for qp in contact_qps(model, count=12, seed=11):
        exact = Quadprog().solve(qp).x
        sol = reference._clarabel(qp)
        raw.append(np.abs(sol.x - exact).max())
        polished.append(np.abs(reference.polish(qp, sol).x - exact).max())
        assert reference.reference_solve(qp, avoid="daqp").by == "quadprog"
    assert max(polished) < 1e-12 < max(raw)


REFERENCE_SWEEP = """
name = "refs"
repeats = 1
[[group]]
label = "g"
scenarios = ["paper-encounter"]
backends = ["daqp", "osqp"]
set = ["duration=0.05"]
"""


@pytest.mark.parametrize("quadprog", [True, False])
def test_results_readme_says_which_reference_ran(tmp_path, monkeypatch, quadprog: bool) -> None:
    """summary.csv's reference_solver and results/README.md's sentence come from what ran:
    DAQP against quadprog, or (quadprog gone) against the polished Clarabel."""
    import pandas as pd

    from scara_qp.cli import main

    if quadprog:
        pytest.importorskip("quadprog")
    else:
        monkeypatch.delitem(reference.REFERENCES, "quadprog")
    (tmp_path / "refs.toml").write_text(REFERENCE_SWEEP)
    out = tmp_path / "out"
    assert main(["-q", "bench", str(tmp_path / "refs.toml"), "--out", str(out), "--format", "png",
                 "--quick"]) == 0  # fmt: skip
    df = pd.read_csv(out / "summary.csv", keep_default_na=False)
    by = "quadprog" if quadprog else "clarabel+polish"
    assert dict(zip(df["backend"], df["reference_solver"], strict=True)) == {
        "daqp": by,
        "osqp": "daqp",
    }
    readme = " ".join((out / "README.md").read_text().split())
    assert f"`daqp` against {by}; every other backend against daqp." in readme

"""Run identity: what a sweep's tasks are (populations, grids of scenario fields and backend
options, budgets) and when an earlier row may stand for one (same key, version, commit and
sources), so a resumed sweep never publishes rows made under other settings or code."""

from __future__ import annotations

from pathlib import Path

import pytest

import scara_qp.study.harness as harness
from scara_qp import ConfigError, load
from scara_qp.study.environment import provenance
from scara_qp.study.harness import read_results, reusable, run_sweep
from scara_qp.study.integrity import ResultsError
from scara_qp.study.sweep import population, read_sweep

BASE = """\
name = "ids"
repeats = 1
quick_steps = 40

[[group]]
label = "a"
scenarios = ["paper-encounter"]
backends = ["daqp"]
set = ["duration=0.2"{extra_a}]

[[group]]
label = "b"
scenarios = ["paper-encounter"]
backends = ["daqp"]
set = ["duration=0.2"{extra_b}]
"""


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return str(path)


def test_two_groups_that_differ_only_by_an_override_are_two_runs(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE.format(extra_a=', "safety.d0=0.03"', extra_b=', "safety.d0=0.05"'))
    sweep = read_sweep(path)
    assert len(sweep.tasks) == 2 and len({t.digest for t in sweep.tasks}) == 2
    df = run_sweep(sweep, tmp_path / "out", keep_traces=False)
    assert sorted(df["d0"]) == [0.03, 0.05] and set(df["group"]) == {"a", "b"}
    assert (df["error"] == "").all()


def test_the_same_run_asked_twice_runs_once_for_both_groups(tmp_path: Path) -> None:
    sweep = read_sweep(_write(tmp_path, BASE.format(extra_a="", extra_b="")))
    assert len(sweep.tasks) == 1 and sweep.tasks[0].groups == ("a", "b")


def _one(tmp_path: Path) -> str:
    """A sweep of one group, one run."""
    return _write(tmp_path, BASE.format(extra_a="", extra_b="").split('[[group]]\nlabel = "b"')[0])


def test_quick_rows_are_not_reused_by_a_full_run_nor_the_reverse(tmp_path: Path) -> None:
    path, out = _one(tmp_path), tmp_path / "out"
    quick = run_sweep(read_sweep(path, quick=True), out, keep_traces=False)
    assert quick["quick"].all() and (quick["steps"] == 40).all()
    full_sweep = read_sweep(path)
    assert not reusable(read_results(out / "summary.csv"), full_sweep).any()
    with pytest.raises(ResultsError, match="holds 1 rows this sweep does not run"):
        run_sweep(full_sweep, out, keep_traces=False)  # it would drop the quick rows
    full = run_sweep(full_sweep, out, keep_traces=False, force=True)
    assert full.attrs["reused"] == 0 and full.attrs["dropped"] == len(quick)
    assert not full["quick"].any() and (full["steps"] == 200).all() and len(full) == len(quick)
    again = run_sweep(read_sweep(path, quick=True), out, keep_traces=False, force=True)
    assert again.attrs["reused"] == 0 and again["quick"].all()
    same = run_sweep(read_sweep(path, quick=True), out, keep_traces=False)
    assert same.attrs["reused"] == len(same) and same.attrs["dropped"] == 0


def test_an_edited_set_is_run_again(tmp_path: Path) -> None:
    path, out = _one(tmp_path), tmp_path / "out"
    run_sweep(read_sweep(path), out, keep_traces=False)
    Path(path).write_text(Path(path).read_text().replace('"duration=0.2"', '"duration=0.1"'))
    df = run_sweep(read_sweep(path), out, keep_traces=False, force=True)
    assert df.attrs["reused"] == 0 and (df["steps"] == 100).all()


@pytest.mark.parametrize("field", ["version", "commit", "code"])
def test_a_changed_version_commit_or_code_forces_a_rerun(
    tmp_path: Path, monkeypatch, field: str
) -> None:
    path, out = _one(tmp_path), tmp_path / "out"
    first = run_sweep(read_sweep(path), out, keep_traces=False)
    assert (first[field] == provenance()[field]).all()
    other = provenance() | {field: "something-else"}
    monkeypatch.setattr(harness, "provenance", lambda: other)
    df = run_sweep(read_sweep(path), out, keep_traces=False)
    assert df.attrs["reused"] == 0 and df.attrs["dropped"] == len(first)
    assert (df[field] == "something-else").all()


def test_population_names_cycle_robot_counts_and_count_seeds() -> None:
    names = population({"robots": [2, 4], "count": 7, "first_seed": 10})
    assert names == [f"random-{2 + k % 3}:seed={10 + k}" for k in range(7)]


GRID = """\
name = "grid"
repeats = 2
quick_steps = 20
quick_population = 2

[[group]]
label = "pop"
population = {{ robots = [2, 3], count = 4 }}
backends = ["rnn"]
options = {{ k0 = [1e3, 1e5], rho = [1.0, 10.0] }}
grid = {{ "safety.d0" = [0.03, 0.04] }}
timing_scenarios = 1
{budget}
"""


def test_grids_cross_options_fields_and_population(tmp_path: Path) -> None:
    sweep = read_sweep(_write(tmp_path, GRID.format(budget="")))
    specs = {t.backend for t in sweep.tasks}
    assert specs == {"rnn:k0=1000.0", "rnn:k0=1000.0,rho=10.0", "rnn", "rnn:rho=10.0"}
    assert {t.variant for t in sweep.tasks} == {"safety.d0=0.03", "safety.d0=0.04"}
    # 4 specs x 2 variants x (4 scenarios at repeat 0 + 1 timed)
    assert len(sweep.tasks) == 4 * 2 * (4 + 1)
    assert {t.population for t in sweep.tasks} == {"4 random-N (N = 2..3, seeds 0..3)"}
    for t in sweep.tasks:
        assert load(t.scenario, list(t.overrides)).d0 == float(t.variant.split("=")[1])
    quick = read_sweep(_write(tmp_path, GRID.format(budget="")), quick=True)
    assert {t.scenario for t in quick.tasks} == {"random-2:seed=0", "random-3:seed=1"}


def test_a_budget_cuts_costly_points_to_a_listed_subset(tmp_path: Path) -> None:
    """Estimated work per run = steps x max(1, k0 dt max(1, rho)) = 3000 x (1, 10, 100, 1000)
    for the four specs: under a budget of 2e6 the first three run on all 4 scenarios (at most
    1.2e6), the last on none (one run alone, 3e6, passes it): listed as a subset of 0 of 4."""
    sweep = read_sweep(_write(tmp_path, GRID.format(budget="budget = 2e6")))
    runs = {}
    for t in sweep.tasks:
        if t.repeat == 0 and t.variant == "safety.d0=0.03":
            runs[t.backend] = runs.get(t.backend, 0) + 1
    assert runs == {"rnn:k0=1000.0": 4, "rnn:k0=1000.0,rho=10.0": 4, "rnn": 4}
    subsets = {(s.backend, s.runs, s.of) for s in sweep.subsets}
    assert subsets == {("rnn:rho=10.0", 0, 4)}


@pytest.mark.parametrize(
    "group, field, message",
    [
        ('scenarios = ["paper-free"]\npopulation = { count = 3 }', "population.robots",
         "missing required field"),
        ("population = { robots = [1, 4], count = 3 }", "population.robots", "2 <= min"),
        ("population = { robots = [2, 4], count = 0 }", "population.count", ">= 1"),
        ("population = { robots = [2, 4], count = 2, family = \"line\" }", "population.family",
         "one of random"),
        ('scenarios = ["paper-free"]\ngrid = { "safety.d0" = [] }', "grid.safety.d0",
         "non-empty list"),
        ('scenarios = ["paper-free"]\ngrid = { "safety.d0" = [-1.0] }', "scenarios[0]", "> 0"),
        ('scenarios = ["paper-free"]\noptions = { nope = [1] }', "backends", "unknown option"),
        ('scenarios = ["paper-free"]\nbudget = -1', "budget", "> 0"),
        ("models = []", "group[0]", "needs scenarios"),
    ],
)  # fmt: skip
def test_bad_population_and_grid_fields_are_named(
    tmp_path: Path, group: str, field: str, message: str
) -> None:
    text = f'name = "x"\n[[group]]\nlabel = "g"\nbackends = ["daqp"]\n{group}\n'
    if "models = []" in group:
        text = 'name = "x"\n[[group]]\nlabel = "g"\nbackends = ["daqp"]\n'
    with pytest.raises(ConfigError) as e:
        read_sweep(_write(tmp_path, text))
    assert field in e.value.field and message in e.value.message


def test_provenance_is_taken_once_per_sweep(tmp_path: Path, monkeypatch) -> None:
    """Every row of one sweep carries the provenance taken when it started (a commit made while
    a sweep runs cannot split its rows), and git is asked once, not once per row."""
    calls = []

    def once():
        calls.append(1)
        return {"version": "v", "commit": f"c{len(calls)}", "code": "d"}

    monkeypatch.setattr(harness, "provenance", once)
    path = _write(tmp_path, BASE.format(extra_a=', "safety.d0=0.03"', extra_b=', "safety.d0=0.05"'))
    df = run_sweep(read_sweep(path), tmp_path / "out", keep_traces=False)
    assert len(calls) == 1 and set(df["commit"]) == {"c1"} and len(df) == 2

"""Inputs that used to mislead (issue 20): a cwd entry named like a preset, errors that blamed
the preset for what --quick or a --set caused, the API's argument types, the rnn's rho in its
substep guard, sweeps that expand beyond any machine, and the memory guard with --out."""

from __future__ import annotations

from pathlib import Path

import pytest

import scara_qp
import scara_qp.study.sweep as sweep_module
from scara_qp.backends import make_backend
from scara_qp.cli import main
from scara_qp.core.errors import BackendError, ConfigError
from scara_qp.model.scenario import load

PREFIX = "scara-qp: error: "


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# M5 ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper-free", "line-2", "random-3:seed=4"])
@pytest.mark.parametrize("kind", ["folder", "file"])
def test_a_cwd_entry_named_like_a_preset_does_not_shadow_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, kind: str
) -> None:
    expected = load(name).to_toml()
    monkeypatch.chdir(tmp_path)
    entry = tmp_path / name
    if kind == "folder":
        entry.mkdir()
    else:
        entry.write_text('name = "impostor"\ndt = 0.5\n')
    assert load(name).to_toml() == expected


def test_a_file_needs_a_suffix_or_a_path(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(load("line-2").to_toml())
    Path("mine").write_text(load("line-2").to_toml())
    assert load("mine.toml").n_robots == 2 and load("./mine").n_robots == 2


# M11 -----------------------------------------------------------------------------------------


def test_a_quick_dt_error_names_quick_steps_not_the_preset() -> None:
    with pytest.raises(ConfigError) as e:
        load("paper-free", max_steps=20)
    text = str(e.value)
    assert "quick_steps" in text and "--quick" in text and "preset paper-free:" not in text


def test_a_set_dt_error_names_the_set_item() -> None:
    with pytest.raises(ConfigError) as e:
        load("paper-free", ["dt=0.5"])
    assert str(e.value).startswith("--set dt=0.5") and "safety.gain" in str(e.value)


# M12 -----------------------------------------------------------------------------------------


def test_run_takes_a_path_and_a_mapping_of_overrides(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(load("line-2").to_toml())
    result = scara_qp.run(path, overrides={"duration": 0.02, "safety.model": "capsules"})
    assert result.record.n_steps == 20 and result.record.scenario.model == "capsules"
    listed = scara_qp.run(path, overrides=["duration=0.02", 'safety.model="capsules"'])
    assert listed.record.scenario.to_toml() == result.record.scenario.to_toml()


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"scenario": None}, "scenario"),
        ({"scenario": 123}, "scenario"),
        ({"backend": None}, "backend"),
        ({"backend": 123}, "backend"),
        ({"overrides": [5]}, "overrides"),
        ({"overrides": "duration=1"}, "overrides"),
        ({"overrides": 7}, "overrides"),
        ({"model": 3}, "model"),
    ],
)
def test_run_names_the_argument_of_the_wrong_type(kwargs: dict, argument: str) -> None:
    args = {"scenario": "line-2", "overrides": ["duration=0.01"]} | kwargs
    with pytest.raises(TypeError, match=f"^scara_qp.run: {argument} "):
        scara_qp.run(**args)


# M9 ------------------------------------------------------------------------------------------


def test_the_rnn_substep_guard_counts_rho() -> None:
    make_backend("rnn:k0=1e3,rho=1e2").start(0.01)  # 1e3 x 0.01 x 100 = 1e3 substeps: fine
    with pytest.raises(BackendError, match="rho"):
        make_backend("rnn:k0=1e3,rho=1e6").start(0.01)  # 1e7 substeps a step


# M10 -----------------------------------------------------------------------------------------

BIG = """\
name = "big"
repeats = 1
[[group]]
label = "g"
{what}
backends = ["daqp"]
"""


@pytest.mark.parametrize(
    ("what", "field"),
    [
        ("population = { robots = [2, 3], count = 10_001 }", "count"),
        (
            'scenarios = ["line-2"]\ngrid = { duration = '
            + str([0.1] * 200)
            + ', "safety.d0" = '
            + str([0.03] * 200)
            + ', "safety.gain" = '
            + str([5.0] * 200)
            + " }",
            "grid",
        ),
    ],
    ids=["population", "grid"],
)
def test_a_sweep_too_large_to_run_is_refused_before_loading(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, what: str, field: str
) -> None:
    loads: list[str] = []

    def counted(name, *args, **kwargs):
        loads.append(name)
        assert len(loads) < 50, "the sweep is expanded before it is bounded"
        return load(name, *args, **kwargs)

    monkeypatch.setattr(sweep_module, "load", counted)
    path = tmp_path / "big.toml"
    path.write_text(BIG.format(what=what))
    with pytest.raises(ConfigError, match=field):
        sweep_module.read_sweep(str(path))


def test_bench_says_how_many_runs_before_it_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(BIG.format(what='scenarios = ["line-2", "line-3"]\nset = ["duration=0.02"]'))
    rc, _, err = cli(capsys, "bench", str(path), "--out", str(tmp_path / "o"))
    assert rc == 0
    lines = err.splitlines()
    assert lines[0] == "scara-qp: sweep big: 2 runs, 2 to run", lines


# L13 -----------------------------------------------------------------------------------------


def test_the_memory_guard_counts_the_files_of_run_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from scara_qp.model.scenario import trace_bytes

    steps = 20_000
    limit = 2 * trace_bytes(steps, 2)  # the arrays fit, their text does not
    monkeypatch.setenv("SCARA_QP_MAX_TRACE_GB", str(limit / 1e9))
    args = ["run", "line-2", "--set", f"duration={steps * 0.01}", "--set", "dt=0.01"]
    rc, _, err = cli(capsys, *args, "--out", str(tmp_path / "o"))
    assert rc == 2 and "trace.csv" in err and "GB" in err, err
    assert not (tmp_path / "o").exists()

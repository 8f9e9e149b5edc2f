"""The `scara-qp` command line: list, run (trace.csv, steps.csv, summary.json), dump-qps, animate,
errors. In-process through scara_qp.cli.main, plus one call of the installed console script."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from scara_qp import simulate, summarize
from scara_qp.backends import REGISTRY, Status, make_backend
from scara_qp.cli import backends_markdown, main
from scara_qp.model import scenario

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = Path(sys.executable).parent / "scara-qp"
SCENARIO, BACKEND, DURATION = "paper-encounter", "daqp", 0.2
TRACE_HEADER = "step,t,robot,q1,q2,dq1,dq2,x,y,x_ref,y_ref"
STEPS_PREFIX = (
    "step,t,build_us,solve_us,step_us,status,iterations,min_point_distance,min_link_clearance,"
    "max_constraint_violation,active_constraints,max_multiplier"
)
METRICS = (
    "tracking_rms",
    "tracking_max",
    "tracking_final_max",
    "min_point_distance",
    "min_link_clearance",
    "link_violations",
    "max_constraint_violation",
    "solve_us_median",
    "solve_us_p95",
    "solve_us_max",
    "fallbacks",
)
SOLVER_PACKAGES = ("numpy", "scipy", "qpsolvers", "daqp", "osqp", "clarabel", "quadprog")


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def run_args(out: Path) -> list[str]:
    """`scara-qp run SCENARIO --backend BACKEND --set duration=DURATION --out out`."""
    return [
        "run",
        SCENARIO,
        "--backend",
        BACKEND,
        "--set",
        f"duration={DURATION}",
        "--out",
        str(out),
    ]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """`scara-qp run paper-encounter --backend daqp --set duration=0.2 --out DIR` and its stdout."""
    out = tmp_path_factory.mktemp("run") / "encounter"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(run_args(out))
    assert rc == 0
    return out, buf.getvalue()


@pytest.fixture(scope="module")
def reference():
    """The same run in-process: scenario and trace."""
    sc = scenario.load(SCENARIO, [f"duration={DURATION}"])
    return sc, simulate(sc, make_backend(BACKEND))


# ---- list -------------------------------------------------------------------------------------


def _listed_backends(text: str) -> list[str]:
    block = text.split("backends:", 1)[1]
    return [m.group(1) for m in re.finditer(r"^  ([\w.-]+): ", block, flags=re.MULTILINE)]


def test_list_names_every_preset_backend_and_family(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run_cli(capsys, "list")
    assert rc == 0
    presets = out.split("presets:", 1)[1].split("backends:", 1)[0]
    names = scenario.preset_names()
    assert {"paper-free", "paper-encounter"} <= set(names)
    for name in names:
        assert re.search(rf"^\s+{re.escape(name)}\s*$", presets, flags=re.MULTILINE), name
    assert "line-N" in presets and "grid-N" in presets
    assert _listed_backends(out) == list(REGISTRY)
    assert "qpsolvers:<solver>" in out


def test_console_script_list_matches_in_process(capsys: pytest.CaptureFixture[str]) -> None:
    assert SCRIPT.exists(), f"{SCRIPT} missing: pip install -e ."
    proc = subprocess.run(
        [str(SCRIPT), "list"], capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 0, proc.stderr
    _, out, _ = run_cli(capsys, "list")
    assert proc.stdout == out


def test_readme_backend_table_is_the_registry() -> None:
    """README's backend table is `scara-qp list --markdown`, generated from the registry."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    table = backends_markdown()
    assert table in readme
    for name in REGISTRY:
        assert f"| `{name}` |" in table


# ---- run --------------------------------------------------------------------------------------


def test_run_prints_one_summary_line(run_dir: tuple[Path, str]) -> None:
    out, stdout = run_dir
    lines = stdout.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads((out / "summary.json").read_text())
    m = summary["metrics"]
    line = lines[0]
    assert line.startswith(f"{SCENARIO} [points] {BACKEND}: {round(DURATION * 1000)} steps")
    assert f"tracking rms {m['tracking_rms']:.3g} m" in line
    assert f"min link clearance {m['min_link_clearance']:.4g} m" in line
    assert f"fallbacks {m['fallbacks']}" in line
    assert line.endswith(str(out))


def test_run_trace_csv_layout(run_dir: tuple[Path, str], reference) -> None:
    out, _ = run_dir
    sc, _ = reference
    text = (out / "trace.csv").read_text()
    assert text.splitlines()[0] == TRACE_HEADER
    df = pd.read_csv(out / "trace.csv")
    S, N = sc.n_steps, sc.n_robots
    assert round(DURATION / sc.dt) == S and N == 3
    assert len(df) == S * N
    np.testing.assert_array_equal(df["step"], np.repeat(np.arange(S), N))
    np.testing.assert_array_equal(df["robot"], np.tile(np.arange(N), S))
    assert df.notna().all().all()


def test_run_trace_csv_values_match_simulate(run_dir: tuple[Path, str], reference) -> None:
    """q at the start of each step, dq applied during it (explicit Euler), end effector from
    forward kinematics of q, reference from the trajectory at t."""
    out, _ = run_dir
    sc, tr = reference
    S, N = sc.n_steps, sc.n_robots
    df = pd.read_csv(out / "trace.csv")
    col = {c: df[c].to_numpy(float).reshape(S, N) for c in df.columns}
    t = col["t"][:, 0]
    np.testing.assert_allclose(t, np.arange(S) * sc.dt, rtol=0, atol=1e-15)
    q = np.stack([col["q1"], col["q2"]], axis=-1)
    dq = np.stack([col["dq1"], col["dq2"]], axis=-1)  # (S, N, 2)
    ee = np.stack([col["x"], col["y"]], axis=-1)
    ref = np.stack([col["x_ref"], col["y_ref"]], axis=-1)
    # the in-process run of the same scenario and backend gives the same numbers
    np.testing.assert_array_equal(q, tr.q)
    np.testing.assert_array_equal(dq.reshape(S, 2 * N), tr.dq)
    np.testing.assert_array_equal(ee, tr.ee)
    np.testing.assert_array_equal(ref, tr.ref)
    # and they are what the columns mean
    np.testing.assert_allclose(q[0], sc.q0, atol=1e-15)
    np.testing.assert_allclose(q[1:], q[:-1] + sc.dt * dq[:-1], rtol=0, atol=1e-14)
    for k in (0, S // 2, S - 1):
        np.testing.assert_allclose(ee[k], sc.arms.forward(q[k]).end_effector, atol=1e-14)
    np.testing.assert_allclose(ref, sc.trajectories(t)[0], atol=1e-14)
    assert np.abs(dq).max() <= sc.qdot_max.max() + 1e-12
    assert 0 < np.linalg.norm(ee - ref, axis=-1).max() < 0.01  # tracks, but not trivially


def test_run_steps_csv(run_dir: tuple[Path, str], reference) -> None:
    out, _ = run_dir
    sc, tr = reference
    header = (out / "steps.csv").read_text().splitlines()[0]
    assert header.startswith(STEPS_PREFIX)
    df = pd.read_csv(out / "steps.csv", keep_default_na=False)
    assert len(df) == sc.n_steps
    np.testing.assert_array_equal(df["step"], np.arange(sc.n_steps))
    assert set(df["status"]) <= {s.value for s in Status}
    assert (df["status"] == "solved").all()
    for c in ("build_us", "solve_us", "step_us"):
        v = df[c].to_numpy(float)
        assert (v > 0).all(), c
    assert (df["step_us"].to_numpy(float) >= df["solve_us"].to_numpy(float)).all()
    np.testing.assert_array_equal(df["min_point_distance"].to_numpy(float), tr.min_point_distance)
    np.testing.assert_array_equal(df["min_link_clearance"].to_numpy(float), tr.min_link_clearance)
    np.testing.assert_array_equal(df["active_constraints"].to_numpy(int), tr.active)
    assert (df["max_constraint_violation"].to_numpy(float) <= 1e-9).all()


def test_run_summary_json(run_dir: tuple[Path, str], reference) -> None:
    out, _ = run_dir
    sc, tr = reference
    data = json.loads((out / "summary.json").read_text())
    assert data["backend"] == BACKEND
    assert data["model"] == "points"
    assert data["scenario"]["name"] == SCENARIO
    assert data["scenario"]["duration"] == DURATION
    # the stored scenario validates back to the one that ran
    again = scenario.validate(data["scenario"], "summary.json")
    assert again.n_steps == sc.n_steps
    np.testing.assert_array_equal(again.q0, sc.q0)
    versions = data["versions"]
    for pkg in SOLVER_PACKAGES:
        assert versions[pkg] == metadata.version(pkg), pkg
    m = data["metrics"]
    for key in METRICS:
        assert key in m, key
        assert isinstance(m[key], int | float), key
    assert m["solve_us_median"] <= m["solve_us_p95"] <= m["solve_us_max"]
    want = summarize(tr)
    for key in METRICS:
        if key.startswith("solve_us"):
            continue  # wall times differ between runs
        assert m[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
    assert m["link_violations"] == 0 and m["fallbacks"] == 0
    assert m["min_link_clearance"] >= sc.d0


def test_run_twice_gives_identical_trace_csv(run_dir: tuple[Path, str], tmp_path: Path) -> None:
    out, _ = run_dir
    assert main(run_args(tmp_path)) == 0
    assert (tmp_path / "trace.csv").read_bytes() == (out / "trace.csv").read_bytes()


def test_run_model_and_set_options(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, out, _ = run_cli(
        capsys,
        "run",
        SCENARIO,
        "--model",
        "capsules",
        "--set",
        "duration=0.02",
        "--set",
        "safety.d0=0.05",
        "--set",
        "safety.link_radius=0.01",
        "--out",
        str(tmp_path),
    )
    assert rc == 0
    assert f"{SCENARIO} [capsules] daqp: 20 steps" in out
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["model"] == "capsules"
    assert data["scenario"]["safety"]["model"] == "capsules"
    assert data["scenario"]["safety"]["d0"] == 0.05
    assert data["scenario"]["safety"]["link_radius"] == 0.01
    assert data["scenario"]["duration"] == 0.02
    assert "(d0 0.05)" in out


def test_run_without_out_prints_but_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    rc, out, _ = run_cli(capsys, "run", "paper-free", "--set", "duration=0.01")
    assert rc == 0
    assert out.startswith("paper-free [points] daqp: 10 steps")
    assert "->" not in out
    assert list(tmp_path.iterdir()) == []


def test_summary_json_keeps_strings_intact(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    desc = "NaN-safe Infinity check"
    rc, _, _ = run_cli(
        capsys,
        "run",
        "paper-free",
        "--set",
        "duration=0.01",
        "--set",
        f'description="{desc}"',
        "--out",
        str(tmp_path),
    )
    assert rc == 0
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["scenario"]["description"] == desc


def test_summary_json_writes_nan_as_null(tmp_path: Path) -> None:
    """opt_error is nan without --reference: summary.json is strict JSON with null there."""
    main(["run", "paper-free", "--set", "duration=0.01", "--out", str(tmp_path)])
    text = (tmp_path / "summary.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert data["metrics"]["opt_error_max"] is None


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "no-such-preset"], "no-such-preset"),
        (["run", "paper-free", "--backend", "no-such-backend"], "unknown backend"),
        (["run", "paper-free", "--set", "safety.d0=-1"], "safety"),
        (["animate", "/nonexistent/run", "--out", "x.gif"], "no such run folder"),
    ],
)
def test_user_errors_exit_2_with_message(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    rc, out, err = run_cli(capsys, *argv)
    assert rc == 2
    assert err.startswith("scara-qp: error:")
    assert message in err
    assert "Traceback" not in err


# ---- animate ----------------------------------------------------------------------------------


def test_animate_writes_gif(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from PIL import Image

    run = tmp_path / "run"
    assert main(["run", SCENARIO, "--set", "duration=0.03", "--out", str(run)]) == 0
    gif = tmp_path / "anim" / "encounter.gif"
    rc, out, _ = run_cli(capsys, "animate", str(run), "--out", str(gif), "--fps", "10")
    assert rc == 0 and str(gif) in out
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames > 1
        assert im.size[0] > 100 and im.size[1] > 100


@pytest.mark.parametrize("spec", ["daqp", "rnn-converged:eps=1e-09,max_iter=100000,rho=10.0," * 2])
def test_the_gif_title_fits_its_frame(spec: str) -> None:
    """animate's title (scenario, model, backend spec) lies inside the 6 x 4 in frame."""
    from matplotlib.figure import Figure

    from scara_qp.study.animate import DPI, fit_title

    fig = Figure(figsize=(6.0, 4.0), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    fit_title(fig, ax, f"random-32:seed=123456 [capsules]\n{spec}")
    fig.draw_without_rendering()
    box = ax.title.get_window_extent()
    assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1
    assert ax.title.get_fontsize() >= 5.0


def test_a_closed_stdout_exits_quietly() -> None:
    """`scara-qp list | head -1`: the reader is gone before anything is written (the pipe's
    read end closed first), so every write fails: no traceback, exit status 141."""
    read, write = os.pipe()
    os.close(read)
    done = subprocess.run(
        [sys.executable, "-m", "scara_qp.cli", "list"],
        stdout=write, stderr=subprocess.PIPE, text=True, timeout=120,
    )  # fmt: skip
    os.close(write)
    assert done.stderr == "" and done.returncode == 141


def test_importing_configures_no_logging() -> None:
    code = (
        "import logging; before = (list(logging.root.handlers), logging.root.level)\n"
        "import scara_qp, scara_qp.api, scara_qp.study.harness, scara_qp.study.plots\n"
        "scara_qp.make_backend('daqp')\n"
        "assert (list(logging.root.handlers), logging.root.level) == before\n"
        "assert logging.getLogger('scara_qp').handlers == []\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]


QUIET_SWEEP = """
name = "loud"
repeats = 1
[[group]]
label = "g"
scenarios = ["paper-free"]
backends = ["daqp"]
set = ["duration=0.02"]
reference = false
"""


def test_quiet_and_verbose(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Default: progress lines; -q: none (warnings only); -v: also the reuse details."""
    sweep = tmp_path / "loud.toml"
    sweep.write_text(QUIET_SWEEP)
    out = str(tmp_path / "out")
    rc, _, err = run_cli(capsys, "bench", str(sweep), "--out", out, "--quick", "--format", "png")
    assert rc == 0 and "[1/1]\n" in err and "rows reused" not in err
    rc, _, err = run_cli(capsys, "-q", "bench", str(sweep), "--out", out, "--quick", "--format",
                         "png")  # fmt: skip
    assert rc == 0 and err == ""
    rc, _, err = run_cli(capsys, "-v", "bench", str(sweep), "--out", out, "--quick", "--format",
                         "png")  # fmt: skip
    assert rc == 0 and "scara-qp: 1 rows reused (from commits " in err


LONG = "a" * 300  # over NAME_MAX (255 bytes) on every common file system


@pytest.mark.parametrize(
    "argv",
    [
        ["run", f"{LONG}.toml"],
        ["run", "line-2", "--out", LONG],
        ["bench", f"{LONG}.toml"],
        ["bench", "--out", f"x/{LONG}"],
        ["dump-qps", "line-2", "--out", f"{LONG}.npz"],
        ["generate", "line-2", "--out", f"{LONG}.toml"],
        ["animate", LONG, "--out", "a.gif"],
    ],
    ids=lambda a: " ".join(x[:8] for x in a),
)
def test_a_name_longer_than_the_file_system_allows_is_a_user_error(
    argv: list[str], capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 2 and "longer than the file system allows" in err, err
    assert len(err) < 300 and list(tmp_path.iterdir()) == []


def test_a_bogus_mplbackend_does_not_matter(tmp_path: Path) -> None:
    """Figures go to files: MPLBACKEND=bogus (matplotlib raises on import) changes nothing."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"} | {"MPLBACKEND": "bogus"}
    run = tmp_path / "run"
    code = (
        "import sys; from scara_qp.cli import main; "
        f"sys.exit(main(['run', 'line-2', '--set', 'duration=0.05', '--out', {str(run)!r}]) or "
        f"main(['animate', {str(run)!r}, '--out', {str(tmp_path / 'a.gif')!r}]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0 and (tmp_path / "a.gif").stat().st_size > 0, proc.stderr


@pytest.mark.parametrize("address", ["ucx://127.0.0.1:8786", "inproc://x", "udp://h:1"])
def test_a_scheduler_protocol_dask_cannot_use_is_a_user_error(
    address: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """ucx:// is registered in Dask but needs UCX-Py: it raised a TypeError from Dask."""
    pytest.importorskip("distributed")
    rc, _, err = run_cli(capsys, "bench", "--out", str(tmp_path / "o"), "--scheduler", address)
    assert rc == 2 and "is not supported; use tcp, tls, ws, wss" in err, err


@pytest.mark.parametrize("fps", ["0", "51", "100000000"])
def test_animate_fps_is_bounded(fps: str, capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    """GIF delays are in 1/100 s: 1e8 frames/s wrote 0 ms frames (viewers play them slowly)."""
    rc, _, err = run_cli(capsys, "animate", str(tmp_path), "--out", "a.gif", "--fps", fps)
    assert rc == 2 and "from 1 to 50" in err, err

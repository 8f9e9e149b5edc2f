"""dump-qps: the closed-loop QP sequence as npz (no pickles), Parquet (qpbenchmark) and .mat,
each re-solved by an independent solver to the command the run applied."""

from __future__ import annotations

import builtins
import tomllib
from pathlib import Path

import numpy as np
import pytest
import qpsolvers

from scara_qp.cli import main
from scara_qp.model import scenario
from scara_qp.simulation.outputs import CONVENTION

SCENARIO, S, N = "paper-encounter", 50, 3


def dump(tmp_path: Path, fmt: str, *extra: str) -> Path:
    path = tmp_path / f"qps.{fmt}"
    argv = ["dump-qps", SCENARIO, "--out", str(path), "--format", fmt, "--set", "duration=0.05"]
    assert main([*argv, *extra]) == 0
    return path


def load_npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def quadprog(H, f, G, h, lb, ub) -> np.ndarray:
    x = qpsolvers.solve_qp(
        P=H, q=f, G=G if h.size else None, h=h if h.size else None, lb=lb, ub=ub, solver="quadprog"
    )
    assert x is not None
    return x


def resolve_all(d: dict[str, np.ndarray]) -> np.ndarray:
    """(T, n) quadprog's answer to every step of a dump's arrays."""
    off = d["row_offsets"]
    return np.stack(
        [
            quadprog(d["H"][k], d["f"][k], d["G"][a:b], d["h"][a:b], d["lb"][k], d["ub"][k])
            for k, (a, b) in enumerate(zip(off[:-1], off[1:], strict=True))
        ]
    )


@pytest.mark.parametrize("cull", [True, False])
def test_npz_loads_without_pickles_and_resolves(tmp_path: Path, cull: bool) -> None:
    """With culling the early steps of paper-encounter have no rows; without it every step has
    24 (8 point rows for each of the 3 robot pairs)."""
    d = load_npz(dump(tmp_path, "npz", "--set", f"safety.cull={str(cull).lower()}"))
    n = 2 * N
    assert all(v.dtype != object for v in d.values())
    assert d["t"].shape == (S,) and d["q"].shape == (S, N, 2) and d["x"].shape == (S, n)
    assert d["H"].shape == (S, n, n) and d["f"].shape == d["lb"].shape == (S, n)
    R = int(d["row_offsets"][-1])
    assert d["row_offsets"].dtype == np.int64 and d["row_offsets"].shape == (S + 1,)
    assert (np.diff(d["row_offsets"]) >= 0).all() and d["row_offsets"][0] == 0
    assert d["G"].shape == (R, n) and d["h"].shape == d["row_feature"].shape == (R,)
    assert d["row_pair"].shape == (R, 2) and d["row_id"].shape == (R,)
    assert str(d["convention"]) == CONVENTION
    if not cull:
        assert R == S * 24
    sc = scenario.validate(tomllib.loads(str(d["scenario"])), "x")
    assert sc.name == SCENARIO and sc.n_steps == S
    np.testing.assert_array_equal(d["q"][0], sc.q0)
    np.testing.assert_allclose(resolve_all(d), d["x"], atol=1e-6)


def test_row_metadata_names_the_rows_geometry(tmp_path: Path) -> None:
    """Each row's h is k1 (|p_ia - p_jb|^2 - d0^2) / 2 for the robots in row_pair and the
    critical points row_feature = 3 a + b, recomputed from q by forward kinematics; its
    coefficients sit in those two robots' columns only."""
    d = load_npz(dump(tmp_path, "npz", "--set", "safety.cull=false"))
    sc = scenario.validate(tomllib.loads(str(d["scenario"])), "x")
    off = d["row_offsets"]
    step = np.repeat(np.arange(S), np.diff(off))
    P = np.stack([sc.arms.forward(q).points for q in d["q"]])  # (S, N, 3, 2)
    i, j = d["row_pair"].T
    a, b = np.divmod(d["row_feature"], 3)
    diff = P[step, i, a] - P[step, j, b]
    np.testing.assert_allclose(d["h"], sc.gain * ((diff**2).sum(1) - sc.d0**2) / 2, atol=1e-12)
    cols = np.arange(2 * N)
    own = (cols // 2 == i[:, None]) | (cols // 2 == j[:, None])
    assert (d["G"][~own] == 0).all()
    assert len(set(d["row_id"][off[0] : off[1]])) == off[1] - off[0]


def test_reference_solution_and_duals(tmp_path: Path) -> None:
    """x_ref solves each QP (stationarity H x + f + G' z + z_box = 0 with z >= 0 checked here,
    independently of the reference's own residual check)."""
    d = load_npz(dump(tmp_path, "npz", "--reference"))
    off = d["row_offsets"]
    assert d["z_ref"].shape == d["h"].shape and (d["z_ref"] >= -1e-12).all()
    for k in range(S):
        G, z = d["G"][off[k] : off[k + 1]], d["z_ref"][off[k] : off[k + 1]]
        x = d["x_ref"][k]
        grad = d["H"][k] @ x + d["f"][k] + G.T @ z + d["z_box_ref"][k]
        assert np.abs(grad).max() < 1e-8, k
    np.testing.assert_allclose(d["x_ref"], d["x"], atol=1e-6)


def test_mat_loads_with_scipy_and_resolves(tmp_path: Path) -> None:
    from scipy.io import loadmat

    m = loadmat(dump(tmp_path, "mat"))
    npz = load_npz(dump(tmp_path, "npz"))
    d = {k: np.asarray(m[k]) for k in npz}
    for k in ("h", "row_offsets", "row_feature", "row_id", "t"):
        d[k] = d[k].ravel()  # 1-D arrays are stored as columns
    d["row_offsets"] = d["row_offsets"].astype(np.int64)
    assert str(m["convention"][0]) == CONVENTION
    for k in ("H", "f", "G", "lb", "ub", "x", "row_pair"):
        np.testing.assert_array_equal(d[k], npz[k], err_msg=k)
    np.testing.assert_allclose(resolve_all(d), npz["x"], atol=1e-6)


def test_parquet_is_a_qpbenchmark_test_set(tmp_path: Path) -> None:
    """qpbenchmark's own ParquetTestSet reads the file; every problem, solved through qpsolvers,
    gives the command the run applied. Without culling every step has 24 rows of 6 variables
    (G not square): each problem's G and h are exactly the npz dump's, row-major (a
    transposed G has the same size and, on rows that never bind, the same answers)."""
    pytest.importorskip("pyarrow")
    ParquetTestSet = pytest.importorskip("qpbenchmark.parquet_test_set").ParquetTestSet

    class Sequence(ParquetTestSet):
        description = "scara-qp sequence"
        title = "scara-qp"
        sparse_only = False

    uncull = ("--set", "safety.cull=false")
    problems = list(Sequence(dump(tmp_path, "parquet", *uncull)))
    d = load_npz(dump(tmp_path, "npz", *uncull))
    x, off = d["x"], d["row_offsets"]
    assert [p.name for p in problems] == [f"{SCENARIO}_points_{k:05d}" for k in range(S)]
    for k, problem in enumerate(problems):
        sol = qpsolvers.solve_problem(problem, solver="quadprog")
        assert sol.found, k
        np.testing.assert_allclose(sol.x, x[k], atol=1e-6, err_msg=f"step {k}")
        G = d["G"][off[k] : off[k + 1]]
        assert G.shape == (24, 2 * N)
        np.testing.assert_array_equal(problem.G, G, err_msg=f"step {k}")
        np.testing.assert_array_equal(problem.h, d["h"][off[k] : off[k + 1]])


def test_format_from_the_suffix(tmp_path: Path) -> None:
    from scipy.io import loadmat

    assert (
        main(["dump-qps", SCENARIO, "--out", str(tmp_path / "q.mat"), "--set", "duration=0.01"])
        == 0
    )
    assert loadmat(tmp_path / "q.mat")["x"].shape == (10, 2 * N)
    assert (
        main(["dump-qps", SCENARIO, "--out", str(tmp_path / "q.bin"), "--set", "duration=0.01"])
        == 0
    )
    assert load_npz(tmp_path / "q.bin")["x"].shape == (10, 2 * N)


def test_unknown_format_is_a_user_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "q.csv"
    assert main(["dump-qps", SCENARIO, "--out", str(out), "--format", "csv"]) == 2
    assert "--format: csv: one of npz, parquet, mat" in capsys.readouterr().err
    assert not out.exists()


def test_parquet_without_pyarrow_says_how_to_install(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_import = builtins.__import__

    def no_pyarrow(name, *args, **kwargs):
        if name.split(".")[0] == "pyarrow":
            raise ImportError("No module named 'pyarrow'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    out = tmp_path / "q.parquet"
    argv = [
        "dump-qps",
        SCENARIO,
        "--out",
        str(out),
        "--format",
        "parquet",
        "--set",
        "duration=0.01",
    ]
    assert main(argv) == 2
    assert "pip install 'scara-qp[qpbenchmark]'" in capsys.readouterr().err
    assert not out.exists()


def test_bench_figure_format_is_checked_first(tmp_path: Path, capsys: pytest.CaptureFixture):
    out = tmp_path / "results"
    assert main(["bench", "--out", str(out), "--format", "png,jpg"]) == 2
    assert "--format: png,jpg: comma-separated, of png, pdf, svg" in capsys.readouterr().err
    assert not out.exists()


def test_every_format_holds_the_reference_and_the_metadata(tmp_path: Path) -> None:
    """npz, mat and parquet with --reference: the same x_ref, z_ref, z_box_ref and solver names,
    and the metadata (backend spec, version, commit, code, environment, scenario digest): npz
    and mat as a JSON text, parquet in the file's key-value metadata. Parquet's A and b are
    null (not empty arrays)."""
    import json

    pq = pytest.importorskip("pyarrow.parquet")
    from scipy.io import loadmat

    import scara_qp
    from scara_qp.core.provenance import provenance

    npz = load_npz(dump(tmp_path, "npz", "--reference", "--backend", "osqp"))
    mat = loadmat(dump(tmp_path, "mat", "--reference", "--backend", "osqp"))
    path = dump(tmp_path, "parquet", "--reference", "--backend", "osqp")
    table = pq.read_table(path)
    meta = json.loads(str(npz["metadata"]))
    sc = scenario.load(SCENARIO, ["duration=0.05"])
    assert meta == {"backend": "osqp", "scenario_digest": sc.digest, **provenance()}
    assert meta["version"] == scara_qp.__version__
    assert json.loads(str(mat["metadata"][0])) == meta
    assert json.loads(table.schema.metadata[b"scara_qp"]) == meta
    off = npz["row_offsets"]
    frame = table.to_pandas()
    assert table.column("A").null_count == table.column("b").null_count == S
    assert list(frame["reference_by"]) == list(npz["reference_by"]) == ["daqp"] * S
    np.testing.assert_array_equal(np.stack(frame["x_ref"]), npz["x_ref"])
    np.testing.assert_array_equal(np.stack(frame["z_box_ref"]), npz["z_box_ref"])
    for k in range(S):
        z = frame["z_ref"][k]
        want = npz["z_ref"][off[k] : off[k + 1]]
        np.testing.assert_array_equal(np.empty(0) if z is None else z, want)
    np.testing.assert_array_equal(mat["x_ref"], npz["x_ref"])
    np.testing.assert_array_equal(mat["z_ref"].ravel(), npz["z_ref"])


def test_the_convention_is_the_one_the_arrays_follow(tmp_path: Path) -> None:
    """The stored convention reads 'Gx <= h' (its text is what a reader of the file goes by),
    and the arrays obey exactly that: the command x of every step satisfies G x <= h
    and the box.
    (test_reference_solution_and_duals checks stationarity of 1/2 x'Hx + f'x.)"""
    assert CONVENTION == "min 1/2 x'Hx + f'x s.t. Gx <= h, lb <= x <= ub"
    d = load_npz(dump(tmp_path, "npz", "--set", "safety.cull=false"))
    assert str(d["convention"]) == CONVENTION
    off, x = d["row_offsets"], d["x"]
    slack = [d["h"][off[k] : off[k + 1]] - d["G"][off[k] : off[k + 1]] @ x[k] for k in range(S)]
    assert min(s.min() for s in slack) >= -1e-9
    assert (d["lb"] <= x).all() and (x <= d["ub"]).all()


def test_the_suffix_is_read_whatever_its_case_and_must_agree_with_format(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """q.MAT is a MAT file (it was npz); --format mat into q.parquet is refused before the
    simulation (it wrote MAT bytes under a Parquet name), and nothing is written."""
    from scipy.io import loadmat

    argv = ["dump-qps", SCENARIO, "--set", "duration=0.01", "--out"]
    assert main([*argv, str(tmp_path / "q.MAT")]) == 0
    assert loadmat(tmp_path / "q.MAT")["x"].shape == (10, 2 * N)
    capsys.readouterr()
    assert main([*argv, str(tmp_path / "q.parquet"), "--format", "mat"]) == 2
    assert "names a .parquet file" in capsys.readouterr().err
    assert not (tmp_path / "q.parquet").exists()

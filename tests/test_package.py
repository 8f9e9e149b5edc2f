"""What a fresh clone shows: version, licence, citation, a self-contained README, extras."""

from __future__ import annotations

import builtins
import datetime
import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
from pathlib import Path

import numpy as np
import pytest

import scara_qp
from scara_qp.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_version_flag(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"scara-qp {scara_qp.__version__}"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["version"] == scara_qp.__version__
    citation = (ROOT / "CITATION.cff").read_text()
    assert f"\nversion: {scara_qp.__version__}\n" in citation


def test_license_and_citation() -> None:
    """An SPDX license string, classifiers, URLs, py.typed; CITATION.cff names the software
    with its version and release date (what GitHub's BibTeX export takes the year from) and the
    paper among its references."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and "License ::" not in " ".join(project["classifiers"])
    assert "Typing :: Typed" in project["classifiers"] and project["urls"]
    assert (ROOT / "scara_qp" / "py.typed").is_file()
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    yaml = pytest.importorskip("yaml")
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0" and citation["license"] == "MIT"
    assert citation["version"] == scara_qp.__version__ and citation["title"].startswith("scara-qp")
    assert isinstance(citation["date-released"], datetime.date)
    (paper,) = citation["references"]
    assert paper["doi"] == "10.1016/j.neucom.2021.05.049" and paper["year"] == 2021
    assert "10.1016/j.neucom.2021.05.049" in (ROOT / "README.md").read_text()


SDIST = ["bench/speed.py", "docs/design.md", "docs/plugins.md", "examples/api.py",
         "examples/plugin/pyproject.toml", "CITATION.cff", "Makefile", "LICENSE", "README.md",
         "scara_qp/py.typed", "scara_qp/model/presets/paper-encounter.toml",
         "scara_qp/study/sweeps/default.toml", "tests/conftest.py"]  # fmt: skip


def test_the_sdist_holds_what_make_bench_needs(tmp_path: Path) -> None:
    """`python -m build --sdist` (no isolation, no network) on a copy of the tracked files:
    bench/, docs/, examples/, CITATION.cff and the Makefile are in it; results/ and caches not."""
    pytest.importorskip("build")
    files = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard"],
        capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    src = tmp_path / "src"
    for name in files:
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    done = subprocess.run(
        [sys.executable, "-m", "build", "--sdist", "--no-isolation", "--outdir", str(tmp_path)],
        cwd=src, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "License classifiers are deprecated" not in done.stderr
    assert "license` as a TOML table is deprecated" not in done.stderr
    (sdist,) = tmp_path.glob("scara_qp-*.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {name.partition("/")[2] for name in tar.getnames()}
    assert set(SDIST) <= names, sorted(set(SDIST) - names)
    assert not any(n.startswith("results/") or "__pycache__" in n for n in names)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_docs_stay_inside_the_repository(doc: Path) -> None:
    """No path that leaves the repository; every relative link names a file that exists."""
    text = doc.read_text()
    assert "../" not in text and "/work" not in text and "shared/" not in text
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not re.match(r"[a-z]+://", target):
            assert (doc.parent / target).exists(), target


def test_readme_loading_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The README's npz loading snippet, on a dump of 2.3 s of paper-encounter."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## QP sequences (dump-qps)")[1]
    snippet = section.split("```python\n")[1].split("```")[0]
    monkeypatch.chdir(tmp_path)
    assert main(["dump-qps", "paper-encounter", "--out", "qps.npz", "--set", "duration=2.3"]) == 0
    scope: dict = {}
    exec(snippet, scope)  # noqa: S102 - the README's own example
    assert scope["h"].size > 0  # the example picks a step with rows
    np.testing.assert_allclose(scope["x"], scope["d"]["x"][scope["k"]], atol=1e-6)


def test_scheduler_without_dask_says_how_to_install(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_import = builtins.__import__

    def no_dask(name, *args, **kwargs):
        if name.split(".")[0] == "dask":
            raise ImportError("No module named 'dask'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    out = tmp_path / "results"
    assert main(["bench", "--out", str(out), "--scheduler", "tcp://127.0.0.1:1", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'scara-qp[cluster]'" in err and "Traceback" not in err
    assert not out.exists()

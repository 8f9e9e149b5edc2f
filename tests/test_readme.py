"""README's code blocks run as written: every ```python and ```sh block, in a fresh folder, the
command line on PATH (what `source .venv/bin/activate` gives). A block may be left out only by an
HTML comment `<!-- not run by tests/test_readme.py: why -->` on the line before it; a block
that needs a file gets it from SETUP first. ```toml blocks parse."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from scara_qp.cli import main

ROOT = Path(__file__).resolve().parents[1]
SKIP = "<!-- not run by tests/test_readme.py:"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def blocks(language: str) -> list[tuple[str, str]]:
    """(the block's first line, its text) of README's blocks in language, skips left out."""
    text = (ROOT / "README.md").read_text()
    out = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rpartition("\n")[2]
        if m.group(1) == language and not before.startswith(SKIP):
            out.append((m.group(2).partition("\n")[0], m.group(2)))
    return out


def _npz(tmp: Path) -> None:
    """The npz snippet reads step 2200 of a dump of paper-encounter: 2.3 s of it."""
    argv = ["dump-qps", "paper-encounter", "--out", str(tmp / "qps.npz"), "--set", "duration=2.3"]
    assert main(argv) == 0


SETUP = {'d = np.load("qps.npz", allow_pickle=False)': _npz}


def test_every_block_is_run_or_says_why_not() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(blocks("python")) >= 2 and len(blocks("sh")) >= 1
    for line in text.splitlines():
        if line.startswith(SKIP):
            assert line.endswith("-->") and len(line) > len(SKIP) + 10, line


@pytest.mark.parametrize("first, block", blocks("python"), ids=lambda v: v[:40])
def test_python_block_runs(first: str, block: str, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for marker, setup in SETUP.items():
        if marker in block:
            setup(tmp_path)
    exec(compile(block, "README.md", "exec"), {"__name__": "__readme__"})  # noqa: S102


@pytest.mark.parametrize("first, block", blocks("sh"), ids=lambda v: v[:40])
def test_sh_block_runs(first: str, block: str, tmp_path: Path) -> None:
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
    done = subprocess.run(
        ["bash", "-eu", "-c", block],  # a pipeline's status is its last command's (head)
        cwd=tmp_path, capture_output=True, text=True, env={**os.environ, "PATH": path},
        timeout=600,
    )  # fmt: skip
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr[-3000:]


@pytest.mark.parametrize("first, block", blocks("toml"), ids=lambda v: v[:40])
def test_toml_block_parses(first: str, block: str) -> None:
    tomllib.loads(block)

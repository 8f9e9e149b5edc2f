"""Where and with what the numbers were made: CPU, Python, package versions, date, git commit."""

from __future__ import annotations

import datetime as dt
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from ..core.jit import source_digest
from ..simulation.outputs import versions


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    info = Path("/proc/cpuinfo")
    if info.exists():
        for line in info.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def git_commit(cwd: Path | None = None) -> dict[str, Any]:
    """HEAD's commit and whether the work tree had uncommitted changes to tracked files."""

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no", "--", "scara_qp", "bench")
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


def provenance() -> dict[str, str]:
    """What made a result row: the package version, HEAD's commit ('none' outside git) and the
    digest of the package's sources (which catches uncommitted changes)."""
    from ..core.version import __version__

    commit = git_commit(Path(__file__).resolve().parents[2])["commit"] or "none"
    return {"version": __version__, "commit": commit, "code": source_digest()}


def environment(**extra: Any) -> dict[str, Any]:
    """environment.json's content; extra keys describe the run (sweep, quick, workers...)."""
    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "machine": platform.machine(),
        "system": platform.platform(),
        "python": platform.python_version(),
        "versions": versions(),
        "blas_env": {k: os.environ[k] for k in sorted(os.environ) if k.startswith("OPENBLAS")},
        **git_commit(Path(__file__).resolve().parents[2]),
        **extra,
    }

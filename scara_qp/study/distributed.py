"""Accuracy runs of a sweep on a Dask distributed cluster (`scara-qp bench --scheduler ADDRESS`).

Only accuracy runs go there: timing runs stay local and serial. Each task runs the pure
function the harness hands over (harness.execute, as on the local pool), so the rows are
identical to a local run.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

from ..core.errors import ScaraQPError
from .sweep import Task


def run_on_cluster(
    tasks: list[Task],
    execute: Callable[..., dict[str, Any]],
    keep: str | None,
    made_by: dict[str, str],
    address: str,
) -> Iterator[dict[str, Any]]:
    """Rows of the tasks as the cluster at `address` finishes them, stamped with made_by (the
    sweep's provenance), each made by execute(task, keep_dir=keep, made_by=made_by).
    Traces (keep) are written by the workers, so keep must be a path they share with this one."""
    from dask.distributed import Client, as_completed

    try:
        client = Client(address, timeout="3s")
    except (OSError, TimeoutError, ValueError) as e:  # ValueError: not an address
        raise ScaraQPError(
            f"--scheduler {address}: cannot reach the Dask scheduler ({e})"
        ) from None
    try:
        futures = client.map(execute, tasks, keep_dir=keep, made_by=made_by, pure=False)
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()


def require_dask() -> None:
    """Raise a ScaraQPError saying how to install Dask when it is missing (an optional extra)."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise ScaraQPError(
            "--scheduler needs Dask distributed, an optional extra: pip install 'scara-qp[cluster]'"
        ) from None

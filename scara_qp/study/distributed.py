"""Accuracy runs of a sweep on a Dask distributed cluster (`scara-qp bench --scheduler ADDRESS`).

Only accuracy runs go there: timing runs stay local and serial. Each task runs the pure
function the harness hands over (harness.execute, as on the local pool), so the rows are
identical to a local run.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

from ..core.errors import ScaraQPError
from .sweep import Task

NO_WORKER_S = 60.0  # [s] a cluster without any worker this long: its pending runs are lost
POLL_S = 1.0  # [s] how often the cluster's workers are counted while runs are pending


def run_on_cluster(
    tasks: list[Task],
    execute: Callable[..., dict[str, Any]],
    failed: Callable[[Task, dict[str, str], str], dict[str, Any]],
    keep: str | None,
    made_by: dict[str, str],
    address: str,
) -> Iterator[dict[str, Any]]:
    """Rows of the tasks as the cluster at `address` finishes them, stamped with made_by (the
    sweep's provenance), each made by execute(task, keep_dir=keep, made_by=made_by).
    Traces (keep) are written by the workers, so keep must be a path they share with this one.
    A task the cluster loses (its worker killed again and again: KilledWorker) and every
    pending task once the cluster has had no worker for NO_WORKER_S is a row of
    failed(task, made_by, error), so a bench ends instead of waiting forever."""
    from dask.distributed import Client, wait

    try:
        client = Client(address, timeout="3s")
    except (OSError, TimeoutError, ValueError) as e:  # ValueError: not an address
        raise ScaraQPError(
            f"--scheduler {address}: cannot reach the Dask scheduler ({e})"
        ) from None
    try:
        futures = client.map(execute, tasks, keep_dir=keep, made_by=made_by, pure=False)
        task_of = dict(zip(futures, tasks, strict=True))
        pending, alone_since = set(futures), None
        while pending:
            try:
                finished, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                finished = set()
            for future in finished:
                try:
                    yield future.result()
                except Exception as e:  # noqa: BLE001 - the cluster lost it: a failed row
                    yield failed(task_of[future], made_by, f"{type(e).__name__}: {e}")
            if not pending or client.nthreads():
                alone_since = None
                continue
            alone_since = alone_since or time.monotonic()
            if time.monotonic() - alone_since > NO_WORKER_S:
                lost = (
                    f"LostTask: the Dask cluster at {address} had no worker for "
                    f"{NO_WORKER_S:g} s; a new bench into this folder runs it again"
                )
                for future in pending:
                    yield failed(task_of[future], made_by, lost)
                client.cancel(list(pending))
                return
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

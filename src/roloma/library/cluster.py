"""Dask distributed, imported lazily: a local cluster of worker processes or a client of an
existing scheduler."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..errors import MissingExtra
from .errors import LibraryError


def import_distributed() -> Any:
    """The ``distributed`` module, or :class:`MissingExtra` naming the ``cluster`` extra."""
    try:
        import distributed
    except ModuleNotFoundError:
        raise MissingExtra("distributed", "cluster") from None
    return distributed


@contextmanager
def batch_client(workers: int = 2, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: of the scheduler at ``scheduler`` (``tcp://host:port``), or of
    a new :class:`distributed.LocalCluster` of ``workers`` processes with one thread each
    (closed, with its processes, on exit)."""
    distributed = import_distributed()
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="15s")
        except (OSError, TimeoutError) as exc:
            raise LibraryError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    if workers < 1:
        raise LibraryError(f"a local cluster needs at least 1 worker, got {workers}")
    cluster = distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def worker_pids(client: Any) -> dict[str, int]:
    """Worker address -> process id of every worker of ``client``'s cluster."""
    import os

    return dict(client.run(os.getpid))

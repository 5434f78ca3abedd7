"""Dask backend of ``baliza sweep`` (optional extra ``dask``: ``pip install baliza[dask]``).

The same chunks as the local backend (:func:`verify.sweep.run_chunk`) are
submitted to a Dask cluster: an existing scheduler (``--scheduler
tcp://host:8786``) or, when none is given, a :class:`distributed.LocalCluster`
started for the sweep and closed after it. Rows come back as chunks finish,
so the CSV is appended and ``--resume`` works exactly as locally.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from typing import Any

from baliza.verify.sweep.grid import Executor, SweepSpec, run_chunk


class DaskUnavailable(RuntimeError):
    """``dask.distributed`` is not installed."""


class SchedulerUnreachable(RuntimeError):
    """The Dask scheduler did not answer within the connect timeout."""


def dask_executor(scheduler: str | None = None, *, workers: int = 2,
                  processes: bool = True, threads_per_worker: int = 1,
                  connect_timeout: float = 10.0) -> Executor:
    """An executor for :func:`verify.sweep.sweep` that runs chunks on Dask.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler; default a new ``LocalCluster``.
    workers : int
        Workers of the local cluster.
    processes : bool
        Local cluster with worker processes (``False``: threads in this
        process, as the tests use).
    threads_per_worker : int
        Threads per local worker (the kernel is numpy-bound: keep 1).
    connect_timeout : float
        Seconds to wait for ``scheduler`` [s]; it is contacted here, before any
        chunk runs, so an unreachable address fails at once with one line.

    Raises
    ------
    DaskUnavailable
        When ``distributed`` cannot be imported.
    SchedulerUnreachable
        When ``scheduler`` does not answer within ``connect_timeout``.
    """
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise DaskUnavailable("the dask backend needs 'pip install baliza[dask]'") from exc

    def execute(spec: SweepSpec, chunks: list[list[tuple[float, float]]]
                ) -> Iterator[list[dict[str, Any]]]:
        cluster: Any = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=max(1, workers), processes=processes,
                                   threads_per_worker=threads_per_worker,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = _connect(Client, scheduler, connect_timeout)
        try:
            futures = submit_chunks(client, run_chunk, spec, chunks)
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    if scheduler is not None:  # fail now, not after the table is loaded and chunked
        _connect(Client, scheduler, connect_timeout).close()
    return execute


def _connect(client_type: Any, scheduler: str, timeout: float) -> Any:
    try:
        return client_type(scheduler, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise SchedulerUnreachable(
            f"cannot reach the Dask scheduler {scheduler!r} within {timeout:g} s "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None


def submit_chunks(client: Any, fn: Callable[[Any, Any], Any], spec: Any,
                  chunks: list[Any]) -> list[Any]:
    """One task ``fn(spec, chunk)`` per chunk, with this process's rule table (see
    :func:`on_worker`); the tasks are named after ``fn``."""
    source = table_source(spec.rules)
    return [client.submit(on_worker, fn, spec, source, ch,
                          key=f"{fn.__name__}-{uuid.uuid4().hex}") for ch in chunks]


def table_source(rules: str) -> tuple[str, str]:
    """The text and file name of the rule table ``rules`` as this process reads it now
    (what the workers are sent: see :func:`on_worker`)."""
    from baliza.rules.loader import read_source

    return read_source(rules)


def on_worker(fn: Callable[[Any, Any], Any], spec: Any, source: tuple[str, str],
              part: Any) -> Any:
    """``fn(spec, part)`` on a Dask worker with the rule table of the client.

    ``source`` is the table's text and file name as the client read them. The worker
    would otherwise load ``spec.rules`` itself: a relative path is then resolved in the
    worker's working directory (not the client's), and a long-lived worker reuses the
    table it cached for an earlier sweep of the same path, even after the file changed.
    Here the table is cached under its name and a hash of its text.
    """
    from baliza.verify.sweep import grid

    text, name = source
    # the spec keeps the user's name of the table (replay commands use it)
    token = grid._GIVEN.set({spec.rules: grid.cached_table(text, name)})
    try:
        return fn(spec, part)
    finally:
        grid._GIVEN.reset(token)

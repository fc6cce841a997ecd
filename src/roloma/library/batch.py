"""Batch planning: every instance of a spec that the library does not record yet.

:func:`run_batch` opens the library folder (taking its lock, checking the spec's hash), lists
the instances without a row (and, with ``retry_failed``, the failed ones), submits one
:func:`~roloma.library.worker.plan_instance` task each to Dask (a local cluster of
``workers`` processes with one thread each, an existing scheduler, or a given client) or runs
them in this process (``workers=0``), and commits each result as it arrives: file first,
then row. Ctrl-C cancels the tasks in flight and loses only them; running the same batch
again plans what is missing.

A worker process that dies (killed, out of memory) has its task re-run by Dask on another
worker; a task whose workers keep dying (Dask's ``KilledWorker``) is reported as lost and is
not recorded, so the next run plans it again. An unexpected exception in a task (a bug, not a
:class:`~roloma.errors.RolomaError`) is recorded as a failed row whose reason starts with
``internal error``.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .cluster import SchedulerConfig
from .spec import BatchSpec, Instance
from .store import IndexRow, LibraryStore
from .worker import InstanceJob, InstanceOutcome, Planner, plan_instance


@dataclass
class BatchReport:
    """What a batch run did.

    Attributes:
        directory: The library folder.
        total: Instances in the spec.
        already: Instances recorded before this run (and not retried).
        submitted: Instances this run planned (or tried to).
        planned, failed: Rows this run committed, by status.
        skipped: Tasks whose worker found the instance recorded already.
        lost: Ids of instances whose workers kept dying (not recorded).
        missing_files: Planned rows found without their file, or with a file that does not
            match the index's checksum (truncated, changed): planned again.
        interrupted: Stopped by Ctrl-C (or a hook raising ``KeyboardInterrupt``).
        wall_time_s: Time from the first submission to the last result [s].
        workers: Worker processes (0: this process).
    """

    directory: Path
    total: int
    already: int = 0
    submitted: int = 0
    planned: int = 0
    failed: int = 0
    skipped: int = 0
    lost: list[str] = field(default_factory=list)
    missing_files: int = 0
    interrupted: bool = False
    wall_time_s: float = 0.0
    workers: int = 0

    @property
    def finished(self) -> int:
        """Rows committed by this run."""
        return self.planned + self.failed

    @property
    def remaining(self) -> int:
        return self.total - self.already - self.finished - self.skipped

    @property
    def complete(self) -> bool:
        """Every instance of the spec is recorded."""
        return self.remaining == 0

    @property
    def instances_per_min(self) -> float:
        return 60.0 * self.finished / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    def format(self) -> str:
        where = f"{self.workers} worker process(es)" if self.workers else "this process"
        lines = [f"library {self.directory}: {self.total} instances; {self.already} recorded before this run"]
        if self.submitted:
            lines.append(
                f"  this run: {self.planned} planned, {self.failed} failed, {self.skipped} already recorded by "
                f"a worker, in {self.wall_time_s:.1f} s on {where} ({self.instances_per_min:.2f} instances/min)")
        else:
            lines.append("  this run: nothing to plan")
        if self.missing_files:
            lines.append(f"  {self.missing_files} planned row(s) had lost their file or its file was damaged; "
                         f"planned again")
        if self.lost:
            lines.append(f"  lost (workers kept dying; re-run to retry): {', '.join(self.lost)}")
        if self.interrupted:
            lines.append(f"  INTERRUPTED: {self.remaining} instance(s) remain; run the same command again to resume")
        elif self.complete:
            lines.append("  complete: every instance is recorded")
        return "\n".join(lines)


def pending_instances(store: LibraryStore, spec: BatchSpec, retry_failed: bool = False) -> tuple[list[Instance], int]:
    """The instances ``store`` does not record (with ``retry_failed``: or records as failed),
    and how many planned rows lack their file or have a damaged one (checked by checksum)."""
    rows = store.rows()
    todo, missing_files = [], 0
    for inst in spec.instances():
        row = rows.get(inst.instance_id)
        if store.is_recorded(row):
            if not (retry_failed and row is not None and row.status == "failed"):
                continue
        elif row is not None and row.status == "planned":
            missing_files += 1
        todo.append(inst)
    return todo, missing_files


def run_batch(
    spec: BatchSpec,
    directory: str | os.PathLike,
    *,
    workers: int = 2,
    scheduler: str | SchedulerConfig | None = None,
    client: Any = None,
    retry_failed: bool = False,
    limit: int | None = None,
    planner: Planner | None = None,
    progress: bool = True,
    on_row: Callable[[IndexRow], None] | None = None,
) -> BatchReport:
    """Plan every instance of ``spec`` that the library in ``directory`` does not record.

    Args:
        spec: The batch spec.
        directory: Library folder (created if needed).
        workers: Processes of the local Dask cluster (one thread each); 0 runs the instances
            one after the other in this process, without Dask.
        scheduler: An existing Dask scheduler to use instead (``tcp://host:port``, or a
            :class:`~roloma.library.cluster.SchedulerConfig` with TLS certificates), checked
            before the folder is opened. It must be trusted (Dask exchanges pickles). The
            workers need roloma installed; they do not need to see ``directory``.
        client: An existing ``distributed.Client`` to use instead (tests).
        retry_failed: Plan the instances recorded as failed again.
        limit: Plan at most this many instances in this run.
        planner: The planning step (default :func:`~roloma.library.worker.plan_and_analyse`).
        progress: Show a progress bar (done / failed / remaining, ETA).
        on_row: Called with each committed row (a hook; raising ``KeyboardInterrupt`` in it
            stops the run as Ctrl-C does).

    Returns:
        The run's :class:`BatchReport`. Ctrl-C does not raise: ``report.interrupted`` is set.
    """
    directory = Path(directory)
    if isinstance(scheduler, str):
        scheduler = SchedulerConfig.parse(scheduler)
    with LibraryStore.open_for_batch(directory, spec) as store:
        todo, missing_files = pending_instances(store, spec, retry_failed)
        total = len(spec.instances())
        already = total - len(todo)
        if limit is not None:
            todo = todo[: max(limit, 0)]
        inline = workers == 0 and client is None and scheduler is None
        report = BatchReport(directory, total, already=already, submitted=len(todo), missing_files=missing_files,
                             workers=0 if inline else workers)
        if not todo:
            return report
        jobs = [InstanceJob(spec, inst, str(directory.resolve()), retry_failed) for inst in todo]
        bar = _progress_bar(total, report.already, enabled=progress)
        t0 = time.perf_counter()
        try:
            if inline:
                _consume(_run_inline(jobs, planner), store, report, bar, on_row)
            elif client is not None:
                report.workers = len(client.scheduler_info().get("workers", {}))
                _consume(_run_dask(client, jobs, planner, report), store, report, bar, on_row)
            else:
                from .cluster import batch_client

                with batch_client(workers, scheduler) as own:
                    report.workers = len(own.scheduler_info().get("workers", {})) or workers
                    _consume(_run_dask(own, jobs, planner, report), store, report, bar, on_row)
        except KeyboardInterrupt:
            report.interrupted = True
        finally:
            report.wall_time_s = time.perf_counter() - t0
            bar.close()
    return report


def _consume(outcomes: Generator[InstanceOutcome, None, None], store: LibraryStore, report: BatchReport, bar: Any,
             on_row: Callable[[IndexRow], None] | None) -> None:
    try:
        _commit_all(outcomes, store, report, bar, on_row)
    finally:
        outcomes.close()  # now, not at garbage collection: cancels the tasks still queued


def _commit_all(outcomes: Iterator[InstanceOutcome], store: LibraryStore, report: BatchReport, bar: Any,
                on_row: Callable[[IndexRow], None] | None) -> None:
    for outcome in outcomes:
        if outcome.skipped:
            report.skipped += 1
        elif outcome.row is not None:
            store.commit(outcome.row, outcome.trajectory)
            if outcome.row.status == "planned":
                report.planned += 1
            else:
                report.failed += 1
        bar.set_postfix_str(f"planned {report.planned}, failed {report.failed}, remaining {report.remaining}",
                            refresh=False)
        bar.update(1)
        if on_row is not None and outcome.row is not None:
            on_row(outcome.row)


def _internal_error(job: InstanceJob, exc: BaseException) -> InstanceOutcome:
    row = IndexRow.for_instance(job.instance, "failed", failure_reason=f"internal error: {type(exc).__name__}: {exc}",
                                finished_at=time.time())
    return InstanceOutcome(job.instance.instance_id, row=row)


def _run_inline(jobs: list[InstanceJob], planner: Planner | None) -> Generator[InstanceOutcome, None, None]:
    for job in jobs:
        try:
            outcome = plan_instance(job, planner)
        except Exception as exc:  # noqa: BLE001 - recorded in the index, as on Dask workers
            outcome = _internal_error(job, exc)
        yield outcome


def _run_dask(client: Any, jobs: list[InstanceJob], planner: Planner | None,
              report: BatchReport) -> Generator[InstanceOutcome, None, None]:
    from .cluster import import_distributed

    distributed = import_distributed()
    token = uuid.uuid4().hex[:8]
    futures = {}
    for job in jobs:
        inst = job.instance
        fut = client.submit(plan_instance, job, planner, key=f"roloma-plan-{inst.instance_id}-{token}",
                            priority=-inst.ordinal)
        futures[fut.key] = (fut, job)
    pending = dict(futures)
    try:
        for fut in distributed.as_completed([f for f, _ in futures.values()]):
            _, job = pending.pop(fut.key)
            if fut.status == "finished":
                outcome = fut.result()
            elif fut.status == "error":
                exc = fut.exception()
                if _is_infrastructure(exc, distributed):  # not the instance's fault: plan it next run
                    report.lost.append(job.instance.instance_id)
                    fut.release()
                    continue
                outcome = _internal_error(job, exc)
            else:  # cancelled by someone else (another client, a scheduler restart)
                report.lost.append(job.instance.instance_id)
                continue
            fut.release()
            yield outcome
    finally:
        if pending:  # interrupted: stop what is queued (a running solve finishes on its worker)
            client.cancel([f for f, _ in pending.values()])


def _is_infrastructure(exc: BaseException, distributed: Any) -> bool:
    """A worker that kept dying, a lost connection, or a signal (Ctrl-C reaching the worker
    processes too): reported as lost, never recorded as the instance's failure."""
    from distributed.comm.core import CommClosedError

    if not isinstance(exc, Exception):  # KeyboardInterrupt, SystemExit
        return True
    return isinstance(exc, (distributed.KilledWorker, CommClosedError, TimeoutError))


def _progress_bar(total: int, initial: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="inst", desc="batch", disable=not enabled,
                dynamic_ncols=True, smoothing=0.1)

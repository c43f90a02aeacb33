"""The execution engine of the Monte Carlo campaigns: runs in batches on Dask distributed.

:class:`Engine` runs a module-level function over many items, either in this process
(``workers=0``), on a :class:`distributed.LocalCluster` of ``workers`` processes with one
thread each (fmpy's FMU instances are neither thread-safe nor picklable, so every worker
process loads the plant FMU once and keeps it, :func:`worker_plant`), or on an existing Dask
cluster (``scheduler="tcp://host:8786"``, started as Dask documents with ``dask scheduler`` and
``dask worker``; the workers must import the same fsigc).

Items go to the workers in batches (one Dask task runs several flights: a task costs
milliseconds of scheduling, a flight some tens to hundreds). The outcome of every item comes
back to the caller as its batch finishes (:class:`Outcome`, in completion order) so it can be
written to disk at once. A run that raises is retried once on the same worker; if it raises
again it is returned with its error (``Outcome.error``), never dropped. A batch whose worker
died is re-run by Dask elsewhere; one that cannot be finished (every worker lost, Dask's own
limit of retries on lost workers) is returned as not finished (``Outcome.lost``), so a
resumed campaign runs it again.

Ctrl-C (``KeyboardInterrupt``) cancels what is still queued or running and shuts the local
cluster down; the outcomes passed to ``on_outcome`` so far are the finished ones. The local
cluster's worker processes ignore SIGINT (it reaches the whole process group on a terminal):
only the caller decides what an interrupt stops.
"""

from __future__ import annotations

import math
import signal
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Engine", "EngineError", "Outcome", "run_batch", "worker_plant"]


class EngineError(ValueError):
    """Engine settings that cannot be used (workers, batch size, an unreachable scheduler)."""


@dataclass(frozen=True)
class Outcome:
    """What became of one item.

    Attributes
    ----------
    key : Any
        The item's key, as given.
    value : Any
        The function's return value (None when it failed or was lost).
    error : str or None
        ``"ExceptionType: message"`` of the last attempt when every attempt raised.
    attempts : int
        Attempts made (0 when lost).
    first_error : str or None
        The error of the first attempt, also when the retry succeeded.
    lost : bool
        The item's batch could not be finished (its workers died, or it was cancelled): it
        was not run to an end and should be run again.
    error_type : str or None
        The class name of the last attempt's exception; ``message`` its text.
    """

    key: Any
    value: Any = None
    error: str | None = None
    attempts: int = 1
    first_error: str | None = None
    lost: bool = False
    error_type: str | None = None
    message: str | None = None

    @property
    def ok(self) -> bool:
        """True when the item ran to a value."""
        return self.error is None and not self.lost


def worker_plant(fmi_version: int = 2) -> Any:
    """The plant FMU of this process, extracted and loaded once (a fresh instance per run).

    An fmpy FMU is not picklable and costs about 20 ms to extract and load against a few
    microseconds to re-instantiate, so each worker process keeps one per FMI version.
    """
    from fsigc.experiments.campaign import _plant

    return _plant(fmi_version)


def _blas_threads() -> str | None:
    import os

    return os.environ.get("OPENBLAS_NUM_THREADS")


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def run_batch(
    fn: Callable[[Any], Any], items: Sequence[tuple[Any, Any]], retries: int = 1
) -> list[Outcome]:
    """Run ``fn(payload)`` for each ``(key, payload)``; retry a raising item ``retries`` times.

    This is the body of one Dask task (and of the in-process engine). Exceptions are caught
    per item (not ``KeyboardInterrupt`` / ``SystemExit``), so one failing flight does not take
    the others of its batch with it.
    """
    out: list[Outcome] = []
    for key, payload in items:
        first: str | None = None
        for attempt in range(1, retries + 2):
            try:
                value = fn(payload)
            except Exception as exc:
                text = _error_text(exc)
                first = first or text
                if attempt == retries + 1:
                    out.append(
                        Outcome(
                            key, None, text, attempt, first, False, type(exc).__name__, str(exc)
                        )
                    )
                continue
            out.append(Outcome(key, value, None, attempt, first))
            break
    return out


class Engine:
    """Runs batches of flights in this process, on a local Dask cluster, or on a remote one.

    Parameters
    ----------
    workers : int
        0: in this process, no Dask; ``K >= 1``: a :class:`distributed.LocalCluster` of ``K``
        processes with one thread each (ignored with ``scheduler``).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``); its workers run the
        flights.
    timeout : float
        Seconds to wait for the scheduler to answer.

    Use as a context manager (the cluster is started on entry and shut down on exit).

    Raises
    ------
    EngineError
        ``workers`` not a non-negative integer, or a scheduler that does not answer.
    """

    def __init__(self, workers: int = 0, scheduler: str | None = None, timeout: float = 10.0):
        if isinstance(workers, bool) or int(workers) != workers or workers < 0:
            raise EngineError(f"workers must be a non-negative integer, got {workers!r}")
        if scheduler is not None and not isinstance(scheduler, str):
            raise EngineError(f"scheduler must be an address string, got {scheduler!r}")
        self.workers = int(workers)
        self.scheduler = scheduler
        self.timeout = float(timeout)
        self.client: Any = None
        self._cluster: Any = None

    @property
    def distributed(self) -> bool:
        """True when the flights run on Dask (a local or a remote cluster)."""
        return self.scheduler is not None or self.workers > 0

    def __enter__(self) -> Engine:
        if not self.distributed:
            return self
        import logging

        from distributed import Client, LocalCluster

        # Dask's own reports of lost connections (a dead worker or scheduler, the shutdown
        # after Ctrl-C) are not the campaign's: the outcomes say what was lost
        names = [
            n for n in logging.root.manager.loggerDict if n.startswith(("distributed", "tornado"))
        ]
        for name in ("distributed", "tornado", *names):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        if self.scheduler is not None:
            try:
                self.client = Client(self.scheduler, timeout=self.timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise EngineError(
                    f"scheduler {self.scheduler} does not answer: {_error_text(exc)}"
                ) from None
            self._check_worker_threads()
            return self
        # the worker processes inherit an ignored SIGINT (ignored signals survive exec), so a
        # Ctrl-C on the terminal reaches only this process, which stops the campaign itself
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        import dask

        try:
            # the workers' statistical profiler samples every thread every 10 ms: a few per
            # cent of a core the flights would otherwise have (the nanny passes this on)
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    # the scheduler's HTTP routes on a free port of 127.0.0.1 (not 8787, which
                    # another cluster may hold)
                    dashboard_address=":0",
                    silence_logs=logging.CRITICAL,
                )
            self.client = Client(self._cluster)
        finally:
            signal.signal(signal.SIGINT, previous)
        return self

    def _check_worker_threads(self) -> None:
        """Warn about workers whose BLAS may run several threads (results may then differ)."""
        try:
            found = self.client.run(_blas_threads)
        except Exception:  # pragma: no cover - no worker yet, or one going away
            return
        loose = sorted(addr for addr, value in found.items() if value != "1")
        if loose:
            warnings.warn(
                f"{len(loose)} Dask workers do not set OPENBLAS_NUM_THREADS=1 (e.g. started "
                "with --no-nanny): their runs may differ in the last bits from single-threaded "
                "ones; start them with OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1",
                RuntimeWarning,
                stacklevel=3,
            )

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Shut the client (and the local cluster) down; in-process plants are closed."""
        client, cluster = self.client, self._cluster
        self.client = self._cluster = None
        for obj in (client, cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # pragma: no cover - best effort on shutdown
                    pass
        if not self.distributed:
            from fsigc.experiments.campaign import _close_plants

            _close_plants()

    def n_workers(self) -> int:
        """Workers the flights run on (1 for the in-process engine)."""
        if self.client is None:
            return 1
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def map(
        self,
        fn: Callable[[Any], Any],
        items: Iterable[tuple[Any, Any]],
        *,
        batch_size: int | None = None,
        retries: int = 1,
        on_outcome: Callable[[Outcome], None] | None = None,
    ) -> list[Outcome]:
        """Run ``fn`` over ``(key, payload)`` items; the outcomes in completion order.

        Parameters
        ----------
        fn : callable
            A module-level function (it is sent to the workers by reference).
        items : iterable of (key, payload)
            Payloads must pickle.
        batch_size : int, optional
            Items per Dask task; default ``ceil(n / (4 · workers))``, at most 4 (a lost worker
            loses at most the runs of its batch in flight, never a finished one).
        retries : int
            Further attempts of an item that raises (default 1).
        on_outcome : callable, optional
            Called in this process with each :class:`Outcome` as soon as its batch is back.

        Returns
        -------
        list of Outcome
        """
        todo = list(items)
        if batch_size is not None and (
            isinstance(batch_size, bool) or int(batch_size) != batch_size or batch_size < 1
        ):
            raise EngineError(f"batch_size must be a positive integer, got {batch_size!r}")
        results: list[Outcome] = []

        def deliver(batch: list[Outcome]) -> None:
            for outcome in batch:
                results.append(outcome)
                if on_outcome is not None:
                    on_outcome(outcome)

        if not todo:
            return results
        if self.client is None:
            for item in todo:
                deliver(run_batch(fn, [item], retries))
            return results
        size = batch_size or max(1, min(4, math.ceil(len(todo) / (4 * self.n_workers()))))
        batches = [todo[i : i + size] for i in range(0, len(todo), size)]
        from distributed import as_completed

        stamp = time.time_ns()  # unique task keys: a remote scheduler may hold older ones
        futures = {
            self.client.submit(
                run_batch, fn, b, retries, pure=False, key=f"fsigc-batch-{stamp}-{i}"
            ): b
            for i, b in enumerate(batches)
        }
        try:
            for future in as_completed(list(futures)):
                batch = futures[future]
                try:
                    outcomes = future.result()
                except Exception as exc:  # the batch's workers died (KilledWorker), cancelled
                    text = _error_text(exc)
                    outcomes = [
                        Outcome(k, None, text, 0, None, True, type(exc).__name__, str(exc))
                        for k, _ in batch
                    ]
                deliver(outcomes)
                future.release()
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        return results

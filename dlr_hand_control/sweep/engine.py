"""Execution engines: where the samples of a sweep run.

An :class:`Engine` takes the tasks and yields their results *as they finish*. Results carry
their sample index; nothing downstream depends on the order in which they arrive, so every
engine gives the same results for the same tasks.

* :class:`InlineEngine`: one after the other in this process (``--workers 1``);
* :class:`ProcessPoolEngine`: a local pool of ``W`` processes (``--workers W``, the default
  being ``os.cpu_count()``), started with ``forkserver``;
* :class:`DaskEngine`: a Dask distributed cluster (``--scheduler ADDRESS``, or a
  ``distributed.Client`` passed in). Its workers need this package installed.

Stopping: when the consumer stops iterating (Ctrl-C, an error) the generator's ``finally``
cancels every task not yet finished; results already yielded are kept by the consumer.
A task whose worker dies is yielded as a failed result, never dropped.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING, Any, Protocol

from dlr_hand_control.sweep.errors import SweepError
from dlr_hand_control.sweep.tasks import SampleResult, SampleTask, run_sample, worker_failure

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence


class Engine(Protocol):
    """Runs sample tasks somewhere and yields their results as they finish."""

    @property
    def description(self) -> str:
        """One line for reports, e.g. ``local process pool, 2 workers``."""

    def run(self, tasks: Sequence[SampleTask]) -> Iterator[SampleResult]:
        """Yield one result per task, in completion order."""

    def close(self) -> None:
        """Release the engine's resources (pool processes, a client it created)."""


class InlineEngine:
    """Runs the tasks one after the other in this process."""

    @property
    def description(self) -> str:
        """One line for reports."""
        return 'this process (1 worker)'

    def run(self, tasks: Sequence[SampleTask]) -> Iterator[SampleResult]:
        """Yield each task's result as soon as it is computed."""
        for task in tasks:
            yield run_sample(task)

    def close(self) -> None:
        """Nothing to release."""


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent, which cancels the sweep."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class ProcessPoolEngine:
    """A local pool of worker processes (``forkserver``: safe with threads in the parent)."""

    def __init__(self, workers: int | None = None) -> None:
        count = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            msg = f'--workers must be an integer >= 1, got {workers!r}'
            raise SweepError(msg)
        self.workers = count
        self._executor: ProcessPoolExecutor | None = None

    @property
    def description(self) -> str:
        """One line for reports."""
        return f'local process pool, {self.workers} worker{"s" if self.workers != 1 else ""}'

    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            context = multiprocessing.get_context('forkserver')
            context.set_forkserver_preload(['dlr_hand_control.sweep.tasks'])
            self._executor = ProcessPoolExecutor(max_workers=self.workers, mp_context=context,
                                                 initializer=_ignore_sigint)
        return self._executor

    def run(self, tasks: Sequence[SampleTask]) -> Iterator[SampleResult]:
        """Submit every task, yield results as they complete; cancel the rest on exit."""
        pool = self._pool()
        pending: dict[Future[SampleResult], SampleTask] = {
            pool.submit(run_sample, task): task for task in tasks}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: pending[f].key):
                    task = pending.pop(future)
                    error = future.exception()
                    yield worker_failure(task, error) if error is not None else future.result()
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        """Shut the pool down; samples still running finish in the background."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None


class DaskEngine:
    """A Dask distributed cluster, by scheduler address or through a given client."""

    def __init__(self, address: str | None = None, *, client: Any = None) -> None:
        if (address is None) == (client is None):
            msg = 'DaskEngine needs exactly one of a scheduler address or a client'
            raise SweepError(msg)
        self._address = address
        self._client = client
        self._owns_client = client is None

    @property
    def description(self) -> str:
        """One line for reports."""
        client = self._connect()
        workers = len(client.scheduler_info(n_workers=-1).get('workers', {}))
        return f'dask cluster at {client.scheduler.address}, {workers} workers'

    def _connect(self) -> Any:
        if self._client is None:
            try:
                from distributed import Client
            except ImportError as err:
                msg = ('--scheduler needs dask.distributed: pip install dask==2026.11.0 '
                       'distributed==2026.11.0')
                raise SweepError(msg) from err
            try:
                self._client = Client(self._address, timeout='10s')  # type: ignore[no-untyped-call]
            except (OSError, TimeoutError) as err:
                msg = f'cannot connect to the dask scheduler at {self._address}: {err}'
                raise SweepError(msg) from err
        return self._client

    def run(self, tasks: Sequence[SampleTask]) -> Iterator[SampleResult]:
        """Submit every task to the cluster, yield results as they complete."""
        from distributed import as_completed

        client = self._connect()
        futures = {client.submit(run_sample, task, pure=False): task for task in tasks}
        finished: set[Any] = set()
        try:
            for future in as_completed(list(futures)):  # type: ignore[no-untyped-call]
                finished.add(future)
                task = futures[future]
                try:
                    result: SampleResult = future.result()
                except Exception as err:  # a lost worker is a failed sample, never dropped
                    result = worker_failure(task, err)
                yield result
        finally:
            unfinished = [future for future in futures if future not in finished]
            if unfinished:
                client.cancel(unfinished)

    def close(self) -> None:
        """Close the client if this engine created it."""
        if self._owns_client and self._client is not None:
            self._client.close()
            self._client = None

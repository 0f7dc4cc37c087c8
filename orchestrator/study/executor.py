"""Independent runs on Dask's ``distributed`` scheduler, or in this process.

:class:`Executor` is a context manager. Without a scheduler address it starts a
``LocalCluster`` of ``workers`` processes with one thread each (pythonfmu FMUs share
their process's interpreter: one co-simulation per process at a time); with
``scheduler="tcp://HOST:PORT"`` (or ``tls://``, secured by Dask's own configuration,
``distributed.comm.tls.*``) it connects to a running scheduler; ``workers=1`` without
a scheduler runs everything in this process, with no cluster at all.

Two ways to run::

    with Executor(workers=2) as ex:
        results = ex.map(fn, items)                 # input order, raises the first error
        for i, outcome in ex.as_completed(fn, items):   # as they finish
            ...

``fn`` must be a module-level function importable on the workers. Dask's task
``retries`` re-run a task that raised; a task whose worker dies is retried on another
worker up to ``distributed.scheduler.allowed-failures`` times, then its outcome holds
``KilledWorker``. Worker plugins (e.g. the FMU cache) are registered with the client, so
workers that join or restart later get them too.

Every verb that flies independent flights (compare, tune-baselines, identify, tune, sweep)
runs them this way::

    with Executor(workers=args.workers, scheduler=args.scheduler) as ex:
        results = ex.map(run_job, jobs, progress=progress)
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

__all__ = ["Executor", "ExecutorOptions", "Outcome", "default_workers", "remove_scratch"]


#: Dask configuration of the LocalCluster's workers (see :meth:`Executor.__enter__`)
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}


def default_workers() -> int:
    """The number of cores of this machine (at least 1)."""
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class ExecutorOptions:
    """Where and how runs execute (one source of every default).

    Attributes
    ----------
    workers : int or None
        LocalCluster processes (None: :func:`default_workers`); 1 runs in this process.
        Ignored with ``scheduler``.
    scheduler : str or None
        Address of a running scheduler (``tcp://HOST:PORT``, ``tls://...``).
    retries : int
        Dask task retries of a run that raised.
    dashboard : bool
        Serve the LocalCluster's dashboard (on a free port).
    """

    workers: int | None = None
    scheduler: str | None = None
    retries: int = 2
    dashboard: bool = True

    def __post_init__(self):
        if self.workers is not None and (isinstance(self.workers, bool) or self.workers < 1):
            raise ValueError(f"workers = {self.workers!r}: must be an integer >= 1")
        if self.retries < 0:
            raise ValueError(f"retries = {self.retries!r}: must be >= 0")
        if self.scheduler is not None and "://" not in self.scheduler:
            raise ValueError(f"scheduler = {self.scheduler!r}: must be an address such as "
                             "tcp://HOST:PORT or tls://HOST:PORT")


@dataclass(frozen=True)
class Outcome:
    """What one task gave: its value, or the exception it (or its worker) died with."""

    value: object = None
    error: BaseException | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


#: The scratch folders of the LocalClusters open in this process.
_SCRATCH: set[str] = set()


def remove_scratch() -> None:
    """Remove the scratch folders of every LocalCluster still open (for a host that ends
    the process at once, e.g. on a second Ctrl-C, without closing its executors)."""
    for folder in list(_SCRATCH):
        shutil.rmtree(folder, ignore_errors=True)
        _SCRATCH.discard(folder)


def _start_cluster(o: ExecutorOptions, scratch: str):
    """A LocalCluster of ``o.workers`` processes whose workers never see SIGINT, with
    their scratch space in ``scratch`` (a folder of this executor, removed at close).

    SIGINT is blocked in this thread while the cluster starts: the worker processes (and
    the event-loop thread their nannies spawn them from) inherit the blocked mask, so a
    Ctrl-C, which the terminal sends to the whole process group, reaches only this
    client, which cancels and shuts the cluster down in order instead of having every
    worker die at once. A SIGINT that arrives meanwhile is kept pending and handled
    when the start is over (ignoring it, as a ``SIG_IGN`` disposition would, lost it).
    """
    import dask
    from distributed import LocalCluster

    blocked = hasattr(signal, "pthread_sigmask")
    if blocked:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        # The workers' statistical profiler samples every thread every 10 ms and takes
        # the GIL each time, which a co-simulation (Python callbacks at every FMI call)
        # pays for: off on our own workers (the nannies pass this config on).
        dask.config.set(WORKER_CONFIG)
        with dask.config.set({"temporary-directory": scratch}):  # the scheduler's too
            return LocalCluster(
                n_workers=o.workers or default_workers(), threads_per_worker=1,
                processes=True, host="127.0.0.1",
                # loopback only: ":0" bound the dashboard to every interface
                dashboard_address="127.0.0.1:0" if o.dashboard else None,
                silence_logs=logging.ERROR, local_directory=scratch)
    finally:
        if blocked:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class Executor:
    """A LocalCluster, a scheduler's client, or this process (see the module docstring).

    Parameters
    ----------
    workers, scheduler, retries, dashboard :
        As :class:`ExecutorOptions` (or pass ``options``).
    plugins : sequence of distributed.WorkerPlugin
        Registered on every worker; in-process, their ``setup(None)`` runs here.
    options : ExecutorOptions, optional
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 retries: int = 2, plugins: Sequence = (), dashboard: bool = True,
                 options: ExecutorOptions | None = None):
        self.options = options or ExecutorOptions(workers, scheduler, retries, dashboard)
        self.plugins = tuple(plugins)
        self.client = None
        self.cluster = None
        self._scratch: str | None = None
        self._pending: list = []

    # -- life cycle -----------------------------------------------------------------
    @property
    def in_process(self) -> bool:
        """True when runs execute in this process (``workers=1``, no scheduler)."""
        o = self.options
        return o.scheduler is None and (o.workers or default_workers()) == 1

    @property
    def dashboard_link(self) -> str | None:
        """The Dask dashboard's address (None in-process or without a dashboard)."""
        if self.client is None:
            return None
        try:
            return self.client.dashboard_link
        except Exception:
            return None

    def __enter__(self) -> Executor:
        o = self.options
        if self.in_process:
            for plugin in self.plugins:
                plugin.setup(None)
            return self
        from distributed import Client

        from orchestrator.study.cleanup import RemoveExtracted

        try:
            if o.scheduler is not None:
                import dask

                try:  # Dask's own connect timeout (30 s unless configured)
                    timeout = dask.config.get("distributed.comm.timeouts.connect")
                    self.client = Client(o.scheduler, timeout=timeout)
                except OSError as e:  # distributed's connection timeouts are OSErrors
                    raise ConnectionError(f"cannot connect to the Dask scheduler at "
                                          f"{o.scheduler}: {e}") from e
            else:
                self._scratch = tempfile.mkdtemp(prefix="quadfmu-dask-")
                _SCRATCH.add(self._scratch)
                self.cluster = _start_cluster(o, self._scratch)
                self.client = Client(self.cluster)
            for plugin in (RemoveExtracted(), *self.plugins):
                self.client.register_plugin(plugin)
        except BaseException:  # an interruption or a failure while starting: no leftovers
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Cancel what is pending, close the client and the cluster (idempotent)."""
        pending, self._pending = self._pending, []
        client, self.client = self.client, None
        cluster, self.cluster = self.cluster, None
        if client is not None:
            try:
                if pending:
                    client.cancel(pending, force=True)
            except Exception:
                pass
            try:
                client.close(timeout=10)
            except Exception:
                pass
        if cluster is not None:
            try:
                cluster.close(timeout=20)
            except Exception:
                pass
        scratch, self._scratch = self._scratch, None
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
            _SCRATCH.discard(scratch)

    def n_workers(self) -> int:
        """Workers connected now (1 in-process)."""
        if self.client is None:
            return 1
        return len(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    # -- running --------------------------------------------------------------------
    def as_completed(self, fn: Callable, items: Sequence, key: str = "task",
                     ) -> Iterator[tuple[int, Outcome]]:
        """Run ``fn(item)`` for every item; yield ``(index, Outcome)`` as they finish.

        Leaving the loop early (an exception, a ``KeyboardInterrupt``, ``break``) cancels
        the tasks not yet finished.
        """
        items = list(items)
        if self.in_process:
            for i, x in enumerate(items):
                try:
                    yield i, Outcome(fn(x))
                except Exception as exc:  # a task's failure is its outcome
                    yield i, Outcome(error=exc)
            return
        from distributed import as_completed as dask_as_completed

        futures = self.client.map(fn, items, pure=False, retries=self.options.retries,
                                  key=[f"{key}-{i}-{os.urandom(4).hex()}"
                                       for i in range(len(items))])
        index = {f.key: i for i, f in enumerate(futures)}
        self._pending = list(futures)
        done: set = set()
        try:
            for fut in dask_as_completed(futures):
                i = index[fut.key]
                done.add(i)
                try:
                    outcome = Outcome(fut.result())
                except Exception as exc:
                    outcome = Outcome(error=exc)
                fut.release()
                yield i, outcome
        finally:
            rest = [f for j, f in enumerate(futures) if j not in done]
            if rest and self.client is not None:
                try:
                    self.client.cancel(rest, force=True)
                except Exception:
                    pass
            self._pending = []

    def map(self, fn: Callable, items: Sequence,
            progress: Callable[[int, int, object], None] | None = None) -> list:
        """``[fn(x) for x in items]`` on the workers, in input order.

        ``progress(done, total, item)`` is called as results arrive. The first task that
        failed (after its retries) raises its exception, once every task is done.
        """
        items = list(items)
        results: list = [None] * len(items)
        first_error = None
        for done, (i, outcome) in enumerate(self.as_completed(fn, items), start=1):
            if outcome.ok:
                results[i] = outcome.value
            elif first_error is None:
                first_error = outcome.error
            if progress:
                progress(done, len(items), items[i])
        if first_error is not None:
            raise first_error
        return results

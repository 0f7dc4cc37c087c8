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

import ipaddress
import itertools
import logging
import os
import re
import shutil
import signal
import socket
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

__all__ = ["Executor", "ExecutorOptions", "Outcome", "SchedulerAddressError", "check_scheduler",
           "default_workers", "parse_address", "remove_scratch"]


#: Dask configuration of the LocalCluster's workers (see :meth:`Executor.__enter__`)
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}


def default_workers() -> int:
    """The number of cores of this machine (at least 1)."""
    return max(1, os.cpu_count() or 1)


#: The schemes a scheduler address may have: Dask's network transports (``inproc://`` is
#: in-process only, ``ucx://`` needs a library we do not ship).
SCHEMES = ("tcp", "tls")
#: Where the LocalCluster's scheduler, workers, nannies and dashboard listen (loopback;
#: :attr:`ExecutorOptions.host` is the one way to listen elsewhere).
LOOPBACK = "127.0.0.1"
#: Tasks submitted ahead of the results (at least; 4 per worker on larger clusters):
#: :meth:`Executor.as_completed` streams its items, so a study of millions of runs
#: holds only this many on the client and the scheduler at a time.
WINDOW = 512
_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?")


class SchedulerAddressError(ValueError):
    """A ``--scheduler`` address that is malformed or that nothing answers at."""


def parse_address(address: str, flag: str = "--scheduler") -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a scheduler address ``tcp://HOST:PORT`` or ``tls://...``.

    An IPv6 host is written in brackets (``tcp://[::1]:8786``). The port is required.

    Raises
    ------
    SchedulerAddressError
        Naming ``flag``, the value and the rule.
    """
    def bad(rule: str):
        return SchedulerAddressError(f"{flag} = {address!r}: {rule}")

    if not isinstance(address, str) or "://" not in address:
        raise bad("must be an address such as tcp://HOST:PORT or tls://HOST:PORT")
    scheme, _, rest = address.partition("://")
    if scheme not in SCHEMES:
        raise bad(f"the scheme {scheme!r} is not one of {', '.join(s + '://' for s in SCHEMES)}"
                  " (the transports a scheduler on another process is reached by)")
    if any(c in rest for c in "/?#@ \t"):
        raise bad("must be HOST:PORT after the scheme, with no path, user or spaces")
    if rest.startswith("["):
        end = rest.find("]")
        if end < 0:
            raise bad("an IPv6 host in '[' must be closed by ']'")
        host, tail = rest[1:end], rest[end + 1:]
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise bad(f"{host!r} in brackets is not an IPv6 address") from None
        if not tail.startswith(":"):
            raise bad("must give a port: tcp://[HOST]:PORT")
        port_text = tail[1:]
    else:
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise bad("must give a port: tcp://HOST:PORT")
        if ":" in host:
            raise bad("an IPv6 host must be written in brackets: tcp://[::1]:PORT")
        if not host:
            raise bad("gives no host")
        if not _HOST.fullmatch(host):
            raise bad(f"the host {host!r} is not a host name or an IPv4 address")
    if not (port_text.isascii() and port_text.isdigit()) or not 1 <= int(port_text) <= 65535:
        raise bad(f"the port {port_text!r} must be an integer from 1 to 65535")
    return scheme, host, int(port_text)


def connect_timeout() -> float:
    """Dask's connect timeout, s (``distributed.comm.timeouts.connect``, 30 s by default)."""
    import dask
    from dask.utils import parse_timedelta

    return float(parse_timedelta(dask.config.get("distributed.comm.timeouts.connect"), "s"))


def check_scheduler(address: str | None, flag: str = "--scheduler") -> None:
    """Refuse a scheduler address that is malformed or that nothing listens at.

    A verb calls this before it writes anything, so a wrong address leaves no file
    behind. The probe opens one TCP connection to HOST:PORT (and closes it) within Dask's
    connect timeout (:func:`connect_timeout`); the executor's own connection comes later.

    Raises
    ------
    SchedulerAddressError
        Naming ``flag``, the address and the reason.
    """
    if address is None:
        return
    _, host, port = parse_address(address, flag)
    timeout = connect_timeout()
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except TimeoutError:
        raise SchedulerAddressError(
            f"{flag} = {address!r}: nothing answered within {timeout:g} s (Dask's connect "
            "timeout, distributed.comm.timeouts.connect); is the scheduler running and "
            "reachable?") from None
    except OSError as e:
        raise SchedulerAddressError(
            f"{flag} = {address!r}: cannot connect ({e.strerror or e}); is the scheduler "
            "running there?") from None


@dataclass(frozen=True)
class ExecutorOptions:
    """Where and how runs execute (one source of every default).

    Attributes
    ----------
    workers : int or None
        LocalCluster processes (None: :func:`default_workers`); 1 runs in this process.
        Ignored with ``scheduler``.
    scheduler : str or None
        Address of a running scheduler (``tcp://HOST:PORT``, ``tls://...``; checked by
        :func:`parse_address`).
    retries : int
        Dask task retries of a run that raised.
    dashboard : bool
        Serve the LocalCluster's dashboard (on a free port of ``host``).
    host : str
        The IP address the LocalCluster's scheduler, workers, nannies and dashboard
        listen on: loopback (:data:`LOOPBACK`) unless set here, the only way to listen
        elsewhere (docs/sweep.md, What runs where).
    """

    workers: int | None = None
    scheduler: str | None = None
    retries: int = 2
    dashboard: bool = True
    host: str = LOOPBACK

    def __post_init__(self):
        if self.workers is not None and (isinstance(self.workers, bool) or self.workers < 1):
            raise ValueError(f"workers = {self.workers!r}: must be an integer >= 1")
        if self.retries < 0:
            raise ValueError(f"retries = {self.retries!r}: must be >= 0")
        if self.scheduler is not None:
            parse_address(self.scheduler)
        try:
            ipaddress.ip_address(self.host)
        except ValueError:
            raise ValueError(f"host = {self.host!r}: must be an IP address (default "
                             f"{LOOPBACK}, loopback)") from None


def is_cancelled(error: BaseException | None) -> bool:
    """True for a task's cancellation (by us, or by a scheduler connection that was lost)."""
    from concurrent.futures import CancelledError

    return isinstance(error, CancelledError) or \
        type(error).__name__ in ("FutureCancelledError", "CancelledError")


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


def _bracketed(host: str) -> str:
    """An IP address as an address's host part (IPv6 in brackets)."""
    return f"[{host}]" if ":" in host else host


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
                processes=True, host=o.host,
                # the same host: ":0" bound the dashboard to every interface. The
                # scheduler always has an HTTP server (/health, /metrics): on a free port
                # of the host; the dashboard's pages only with bokeh (without it Dask's
                # would serve only "needs bokeh")
                dashboard_address=f"{_bracketed(o.host)}:0",
                scheduler_kwargs={"dashboard": bool(o.dashboard and dashboard_available())},
                silence_logs=logging.ERROR, local_directory=scratch)
    finally:
        if blocked:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


#: the bokeh Dask's dashboard needs (``pip install "quadfmu[dashboard]"``)
DASHBOARD_BOKEH = (3, 1)


def dashboard_available() -> bool:
    """Whether a LocalCluster can serve Dask's dashboard: bokeh >= 3.1 imports (the
    optional extra ``quadfmu[dashboard]``). Without it no dashboard is started and no
    link is printed (docs/sweep.md)."""
    try:
        import bokeh
    except ImportError:
        return False
    try:
        parts = tuple(int(p) for p in str(bokeh.__version__).split(".")[:2])
    except (AttributeError, ValueError):
        return False
    return parts >= DASHBOARD_BOKEH


#: Seconds a scheduler may take to answer Dask's handshake once connected, beyond the
#: connect timeout (distributed waits for it without a limit: a listener that is not a
#: Dask scheduler would hang the verb).
HANDSHAKE_S = 10.0


def _connect(client_cls, address: str, timeout):
    """``client_cls(address, timeout=timeout)``, given up on after the connect timeout
    plus :data:`HANDSHAKE_S` (a TimeoutError naming the address)."""
    import threading

    from dask.utils import parse_timedelta

    box: dict = {}

    def make():
        try:
            box["client"] = client_cls(address, timeout=timeout)
        except BaseException as exc:  # handed to the caller
            box["error"] = exc

    limit = float(parse_timedelta(timeout, "s")) + HANDSHAKE_S
    thread = threading.Thread(target=make, name="quadfmu-connect", daemon=True)
    thread.start()
    thread.join(limit)
    if thread.is_alive():
        raise TimeoutError(f"something accepts connections there, but no Dask scheduler "
                           f"answered within {limit:g} s (the connect timeout, "
                           f"distributed.comm.timeouts.connect, plus {HANDSHAKE_S:g} s); is "
                           "it a Dask scheduler's address?")
    if "error" in box:
        raise box["error"]
    return box["client"]


class Executor:
    """A LocalCluster, a scheduler's client, or this process (see the module docstring).

    Parameters
    ----------
    workers, scheduler, retries, dashboard :
        As :class:`ExecutorOptions` (or pass ``options``).
    plugins : sequence of distributed.WorkerPlugin
        Registered on every worker; in-process, their ``setup(None)`` runs here.
    options : ExecutorOptions, optional
    stop : StopFlag, optional
        The caller's stop object (the CLI's, :mod:`orchestrator.signals`). In-process,
        each task is called as ``fn(item, stop=stop)`` (so a flight stops at its next step)
        and no task starts once it is set (:class:`~orchestrator.cosim.master.Interrupted`
        is raised); Dask workers keep their own handling, and the caller's wait on them
        ends as the CLI's signal handling says (docs/cosim.md, Interruptions).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 retries: int = 2, plugins: Sequence = (), dashboard: bool = True,
                 options: ExecutorOptions | None = None, stop=None):
        self.options = options or ExecutorOptions(workers, scheduler, retries, dashboard)
        self.plugins = tuple(plugins)
        self.stop = stop
        self.client = None
        self.cluster = None
        self._scratch: str | None = None
        self._log_level: int | None = None
        self._pending: dict = {}  # the running as_completed's tasks: key: (index, future)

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
        if self.cluster is not None and not (self.options.dashboard
                                             and dashboard_available()):
            return None
        try:
            return self.client.dashboard_link or None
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

                # a lost scheduler is ours to report (the lost runs, the --resume
                # command): distributed's client would log a traceback for it
                client_log = logging.getLogger("distributed.client")
                self._log_level = client_log.level
                client_log.setLevel(logging.CRITICAL)

                try:  # Dask's own connect timeout (30 s unless configured)
                    timeout = dask.config.get("distributed.comm.timeouts.connect")
                    self.client = _connect(Client, o.scheduler, timeout)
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
        if self.in_process:
            plugins, self.plugins = self.plugins, ()
            for plugin in plugins:
                teardown = getattr(plugin, "teardown", None)
                if teardown is not None:
                    teardown(None)
        pending, self._pending = [f for _, f in self._pending.values()], {}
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
        if self._log_level is not None:
            logging.getLogger("distributed.client").setLevel(self._log_level)
            self._log_level = None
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
    def as_completed(self, fn: Callable, items: Iterable, key: str = "task",
                     window: int | None = None) -> Iterator[tuple[int, Outcome]]:
        """Run ``fn(item)`` for every item; yield ``(index, Outcome)`` as they finish.

        ``items`` is consumed lazily: at most ``window`` tasks are submitted ahead
        (default: :data:`WINDOW`, or 4 per worker when that is more), and the next item is
        taken as a task finishes, so an iterator of millions of items is never held in
        memory. A task the scheduler cancelled (its connection lost, a scheduler that
        died) is yielded with its cancellation as its error, and no further item is
        submitted. Leaving the loop early (an exception, a ``KeyboardInterrupt``,
        ``break``) cancels the tasks not yet finished.
        """
        it = iter(items)
        if self.in_process:
            stop = self.stop
            for i, x in enumerate(it):
                if stop is not None and stop.signal:
                    from orchestrator.cosim.master import Interrupted

                    raise Interrupted(stop.signal)
                try:
                    yield i, Outcome(fn(x) if stop is None else fn(x, stop=stop))
                except Exception as exc:  # a task's failure is its outcome
                    yield i, Outcome(error=exc)
            return
        from distributed import as_completed as dask_as_completed

        if window is None:
            window = max(WINDOW, 4 * self.n_workers())
        count = itertools.count()
        tag = os.urandom(4).hex()
        inflight: dict = {}  # key: (index, future)
        self._pending = inflight

        def submit():
            for x in it:
                i = next(count)
                fut = self.client.submit(fn, x, pure=False, retries=self.options.retries,
                                         key=f"{key}-{i}-{tag}")
                inflight[fut.key] = (i, fut)
                return fut
            return None

        first = []
        for _ in range(window):
            fut = submit()
            if fut is None:
                break
            first.append(fut)
        stream = dask_as_completed(first)
        cancelled = False
        try:
            for fut in stream:
                i, _ = inflight.pop(fut.key)
                try:
                    outcome = Outcome(fut.result())
                except Exception as exc:
                    outcome = Outcome(error=exc)
                    cancelled = cancelled or is_cancelled(exc)
                fut.release()
                if not cancelled:
                    nxt = submit()
                    if nxt is not None:
                        stream.add(nxt)
                yield i, outcome
        finally:
            rest = [f for _, f in inflight.values()]
            inflight.clear()
            if rest and self.client is not None:
                try:
                    self.client.cancel(rest, force=True)
                except Exception:
                    pass
            self._pending = {}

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

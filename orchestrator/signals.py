"""Signal handling for hosts of the co-simulation core (the ``quadfmu`` CLI).

The core installs no handler and keeps no process-wide stop flag: a run stops when the
:class:`~orchestrator.cosim.execution.StopFlag` it was given is set. These helpers are a
host's choice of how signals set one:

- :func:`stop_on_signals`: the first SIGINT or SIGTERM sets the flag (one run stops at
  its next step, ``quadfmu simulate``);
- :func:`interrupt_on_signals`: the first one raises
  :class:`~orchestrator.cosim.execution.Interrupted` at once, unless a step loop that reads
  the flag runs in the main thread, which then stops at its next step (the study verbs);
- a second signal ends the process at once, with no traceback.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from contextlib import contextmanager

from orchestrator.cosim.description.extraction import remove_extracted
from orchestrator.cosim.execution import Interrupted, StopFlag, signal_name

__all__ = ["interrupt_on_signals", "signal_name", "stop_on_signals"]

#: The signals the helpers handle by default.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def stop_on_signals(flag: StopFlag, signals=STOP_SIGNALS,
                    on_second: Callable[[int], None] | None = None):
    """Install handlers that set ``flag`` on the first SIGINT or SIGTERM.

    A Python signal handler runs in the main thread between bytecodes, so a signal that
    arrives while an FMU callback runs is seen after that call returns: no exception is
    raised inside an FMU (which pythonfmu would turn into fmi2Fatal). A second signal ends
    the process at once: ``on_second(signum)`` (e.g. finish a file), the extracted FMUs
    are removed, and ``os._exit(128 + signum)``, with no traceback. Outside the main
    thread nothing is installed. The previous handlers are restored on exit.
    """
    return _handlers(flag, signals, on_second)


@contextmanager
def _handlers(flag: StopFlag, signals, on_second, after_first=None):
    """Handlers of ``signals`` in the main thread: the first sets ``flag`` (then calls
    ``after_first(signum)``), a second calls ``on_second``, removes the extracted FMUs and
    ends the process; the previous handlers are restored on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, _frame):
        if flag.signal:
            try:
                if on_second is not None:
                    on_second(signum)
                remove_extracted()
            finally:
                os._exit(128 + signum)
        flag.signal = signum
        if after_first is not None:
            after_first(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield flag
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


@contextmanager
def interrupt_on_signals(signals=STOP_SIGNALS, on_second: Callable[[int], None] | None = None):
    """Turn the first SIGINT or SIGTERM into :class:`Interrupted`, never inside an FMU.

    Yields a fresh :class:`StopFlag` for the host to pass to its runs
    (``master.run(..., stop=flag)``), which the handler sets. When no step loop reading
    that flag runs in the main thread (``flag.main_loops == 0``) it raises
    :class:`Interrupted` at once (a wait on Dask workers, a report being written); while
    one runs, raising would put the exception inside an FMU callback (which pythonfmu
    turns into fmi2Fatal), so the loop stops at its next step boundary, frees its
    instances and ``master.run`` raises :class:`Interrupted`. A second signal ends the
    process at once as :func:`stop_on_signals` does. The previous handlers are restored
    on exit.
    """
    flag = StopFlag()

    def raise_unless_running(signum):
        if not flag.main_loops:
            raise Interrupted(signum)

    with _handlers(flag, signals, on_second, raise_unless_running):
        yield flag

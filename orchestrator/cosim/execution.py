"""Execution: run a checked assembly from its start to t_N, and say how it ended.

:func:`execute` reads top to bottom: the exchange buffer and the record buffer are laid
out, the instances made (released on every path), the start run, the plan of the
ordering driven block by block by the one step loop, and every failure turned into a
:class:`SimulationError` carrying the rows reached. Nothing here is process-wide: a run
stops only on the :class:`StopFlag` it is given. The timing and the record's rows are
stated in docs/cosim.md (The master's contract; Record: rows and columns).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass

import numpy as np

from orchestrator.cosim.algorithm.exchange import Exchange
from orchestrator.cosim.algorithm.loop import (
    Cursor,
    Statuses,
    StepFailure,
    StepInterrupted,
    step_block,
)
from orchestrator.cosim.algorithm.plan import make_plan
from orchestrator.cosim.algorithm.start import initialise
from orchestrator.cosim.instance import FMUError, FMUInstance, StatusWarning, format_failure
from orchestrator.cosim.observers.progress import Progress
from orchestrator.cosim.observers.record_buffer import (
    RecordBuffer,
    SinkFailure,
    check_record_fits,
)
from orchestrator.cosim.system.checks import CheckedAssembly

__all__ = ["Interrupted", "Outcome", "SimulationError", "StopFlag", "execute",
           "signal_name", "simulate"]


class StopFlag:
    """Asks a running :func:`execute` to stop at the next communication point.

    The step loop reads :attr:`signal` once per step; anything that sets it to a
    non-zero number (a signal handler of the host, another thread) makes the run stop
    cleanly before the next step, with the rows reached (:attr:`Outcome.interrupted`).

    :attr:`main_loops` counts the step loops that read the flag now in the main thread
    (:func:`execute` enters and leaves it): a host's signal handler can tell whether
    raising at once would land inside an FMU call
    (:func:`orchestrator.signals.interrupt_on_signals`).
    """

    __slots__ = ("main_loops", "signal")

    def __init__(self) -> None:
        self.signal = 0
        self.main_loops = 0

    def __bool__(self) -> bool:
        return bool(self.signal)


def signal_name(signum: int) -> str:
    """``SIGINT``, ``SIGTERM`` ... for a signal number (the number itself if unknown)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


class Interrupted(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error
    """A stop flag (or a host's signal handler) stopped the work.

    A ``BaseException``, like ``KeyboardInterrupt``, so that no ``except Exception``
    takes it for a failed run. :func:`simulate` (and ``master.run``) raise it when
    their run was stopped.

    Attributes
    ----------
    signal : int
        The signal's number (the flag's value).
    time : float or None
        Simulation time of the run that was stopped, if one was.
    result : numpy.ndarray or None
        The rows that run recorded (:func:`simulate` only).
    """

    def __init__(self, signum: int, time: float | None = None, result=None):
        at = f" at t = {time!r} s" if time is not None else ""
        super().__init__(f"interrupted ({signal_name(signum)}){at}")
        self.signal = signum
        self.time = time
        self.result = result


class SimulationError(RuntimeError):
    """A co-simulation that stopped on an FMU's status or a Python-level failure.

    Attributes
    ----------
    component : str or None
        The component (FMU instance) concerned.
    call : str
        The FMI call (``"fmi2DoStep"`` ...) or the master's phase.
    time : float or None
        Simulation time.
    variable : str or None
        The variable, when known (parameters).
    reason : str
        The FMU's logged reason, or the Python error.
    result : numpy.ndarray
        The structured record of the rows reached (docs/cosim.md, Record: rows and columns).
    """

    def __init__(
        self,
        message: str,
        result: np.ndarray,
        component: str | None = None,
        call: str = "",
        time: float | None = None,
        variable: str | None = None,
        reason: str = "",
    ):
        super().__init__(message)
        self.result = result
        self.component = component
        self.call = call
        self.time = time
        self.variable = variable
        self.reason = reason




@dataclass(frozen=True)
class Outcome:
    """What a run gives besides raising: the record, the warnings, how it ended.

    Attributes
    ----------
    record : numpy.ndarray
        The structured record (docs/cosim.md, Record: rows and columns).
    warnings : tuple of StatusWarning
        Every fmi2Warning an FMU returned (the run went on).
    ended_by : str or None
        The component that ended the simulation itself (fmi2Discard with
        fmi2Terminated true and no error logged), None when the run reached t_end.
    ended_at : float or None
        The communication point from which that component refused to step.
    reason : str
        That component's logged messages.
    interrupted : int
        The signal number (or other non-zero value) of the :class:`StopFlag` that stopped
        the run at ``ended_at``; 0 when it was not interrupted.
    rows : int
        The number of rows recorded (also when the record went to a sink only).
    """

    record: np.ndarray
    warnings: tuple[StatusWarning, ...] = ()
    ended_by: str | None = None
    ended_at: float | None = None
    reason: str = ""
    interrupted: int = 0
    rows: int = 0



def execute(checked: CheckedAssembly, progress: bool = False, stop: StopFlag | None = None,
            sink: Callable[[np.ndarray], None] | None = None, keep: bool = True) -> Outcome:
    """Run a checked assembly (timing: docs/cosim.md, The master's contract).

    Parameters
    ----------
    checked : CheckedAssembly
        From :func:`orchestrator.cosim.system.checks.check_assembly` or
        :func:`orchestrator.cosim.master.prepare`.
    progress : bool
        Show a tqdm bar on stderr.
    stop : StopFlag, optional
        Read once per step: once set, the run stops at the next communication point with
        the rows reached (:attr:`Outcome.interrupted`). No signal handler is installed
        here (see :mod:`orchestrator.signals`). None: nothing stops the run.
    sink : callable, optional
        Called with each chunk of the record (a structured array of consecutive rows,
        at most ``CHUNK_ROWS``; the interval columns already shifted) as it fills,
        and with the last rows at the end, on every path (failures included).
    keep : bool
        Keep the whole record in memory (:attr:`Outcome.record`); False: the record
        goes to ``sink`` only and ``Outcome.record`` is empty. With ``keep`` a record
        larger than the memory available is refused (:func:`check_record_fits`).

    Returns
    -------
    Outcome
        The record, the warnings, whether an FMU ended the simulation itself or the run
        was interrupted.

    Raises
    ------
    SimulationError
    AssemblyError
        With ``keep``, when the record would not fit in memory (before instantiation).
    """
    if keep:
        check_record_fits(checked, None, keep=True)
    exchange = Exchange(checked)
    record = RecordBuffer(checked, exchange.index, exchange.typed_index, exchange.values,
                          exchange.typed_values, sink=sink, keep=keep)
    stop = stop if stop is not None else StopFlag()  # a flag of its own: nothing sets it
    cursor = Cursor(checked.t_start)
    instances: dict[str, FMUInstance] = {}
    main = threading.current_thread() is threading.main_thread()
    stop.main_loops += main
    try:
        with ExitStack() as stack:
            for comp in checked.assembly.components:
                cursor.at(comp.name, "instantiation")
                instances[comp.name] = stack.enter_context(FMUInstance(
                    comp.name, checked.infos[comp.name],
                    inputs=exchange.real_inputs[comp.name],
                    outputs=exchange.real_outputs[comp.name],
                    output_array=exchange.output_array(comp.name)))
            initialise(checked, exchange, instances, cursor)
            cursor.at(None, "step")
            ended = _step_all(checked, exchange, record, instances, cursor, progress, stop)
            record.finish(cursor.rows)
    except FMUError as exc:
        raise _fmu_failure(record, cursor.rows, exc, checked.t_start) from exc
    except SinkFailure as exc:
        raise _sink_failure(record, cursor, exc) from exc.exc
    except Exception as exc:
        raise _python_failure(record, cursor, checked, exc) from exc
    finally:
        stop.main_loops -= main
    warnings = tuple(w for inst in instances.values() for w in inst.warnings)
    result, rows = record.result(), record.emitted
    if ended is None:
        return Outcome(result, warnings, rows=rows)
    name, time = ended
    if not name:
        return Outcome(result, warnings, None, time, "", interrupted=stop.signal, rows=rows)
    return Outcome(result, warnings, name, time, instances[name].reason(), rows=rows)


def simulate(checked: CheckedAssembly, progress: bool = False,
             stop: StopFlag | None = None) -> np.ndarray:
    """Run a checked assembly and return its whole record (see :func:`execute`); raises
    :class:`Interrupted` when ``stop`` stopped it."""
    outcome = execute(checked, progress, stop=stop)
    if outcome.interrupted:
        raise Interrupted(outcome.interrupted, outcome.ended_at, outcome.record)
    return outcome.record


def _step_all(checked: CheckedAssembly, exchange: Exchange, record: RecordBuffer,
              instances: dict[str, FMUInstance], cursor: Cursor, progress: bool,
              stop: StopFlag) -> tuple[str, float] | None:
    """Step from t_0 to t_N in blocks of the record buffer; returns (component, time) if
    an FMU ended the simulation, ("", time) if the stop flag was seen at time."""
    order = checked.order
    n_steps, t0, h = checked.n_steps, checked.t_start, checked.step
    plan = make_plan(checked, exchange, instances)
    statuses = Statuses([instances[n] for n in order])
    block = record.block
    with Progress(n_steps, progress) as bar:
        try:
            for k0 in range(0, n_steps, block):
                k1 = min(k0 + block, n_steps)
                step_block(k0, k1, t0, h, plan, exchange.values, record, stop, statuses,
                           cursor)
                record.flush(k1)
                bar.steps_done(k1 - k0)
        except StepInterrupted:
            return "", t0 + cursor.k * h
        except FMUError as exc:  # from a typed set or get in the loop: give it its time
            if exc.time is None:
                exc.time = t0 + cursor.k * h
            raise
        except StepFailure as failure:
            # inside the `with`: the instance learns of Error/Fatal before it is freed
            inst = instances[order[failure.index]]
            time = t0 + cursor.k * h
            if statuses.ended(failure, inst):
                return inst.name, time
            raise inst.error(failure.call, failure.status, time) from None
    record.take_row(n_steps)
    cursor.rows = n_steps + 1
    return None


def _python_failure(record: RecordBuffer, cursor: Cursor, checked: CheckedAssembly,
                    exc: Exception) -> SimulationError:
    in_loop = cursor.call == "step"
    time = checked.t_start + cursor.k * checked.step if in_loop else cursor.time
    reason = f"{type(exc).__name__}: {exc}"
    message = format_failure(cursor.component or "master", f"master ({cursor.call})", None,
                             time, None, reason)
    return SimulationError(message, record.finish_after_failure(cursor.rows),
                           cursor.component, cursor.call, time, None, reason)


def _sink_failure(record: RecordBuffer, cursor: Cursor, exc: SinkFailure) -> SimulationError:
    error = exc.exc
    if isinstance(error, OSError) and error.filename:  # name the file, not just the errno
        reason = f"{error.strerror or error}: {error.filename}"
        rows = "writing the rows from"
    else:
        reason = f"{type(error).__name__}: {error}"
        rows = "on the chunk of rows that starts at"
    message = f"the record's sink failed {rows} t = {exc.time!r} s, and the run ended: {reason}"
    return SimulationError(message, record.finish_after_failure(cursor.rows), None, "sink",
                           exc.time, None, reason)


def _fmu_failure(record: RecordBuffer, rows: int, exc: FMUError,
                 t_start: float) -> SimulationError:
    time = t_start if exc.time is None else exc.time
    message = format_failure(exc.component, exc.call, exc.status, time, exc.variable,
                             exc.reason)
    return SimulationError(message, record.finish_after_failure(rows),
                           component=exc.component, call=exc.call, time=time,
                           variable=exc.variable, reason=exc.reason)

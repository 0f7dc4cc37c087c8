"""The fixed-step co-simulation master (docs/timing.md).

Timing
------
* Communication points t_k = t0 + k*h are computed from the integer k, never by adding
  floats; N = round((t_end - t0)/h) and a t_end that is not t0 + N*h (to 1e-9
  relative) is refused. A component with ``every = n`` steps when k % n == 0, with
  step n*h (N must be a multiple of n); between its steps its outputs hold.
* Start (as libcosim): instantiate all, fmi2SetupExperiment(t0, t_N), set the start
  values, enter initialisation mode, read every output and propagate it to the inputs in
  dependency order (re-reading a direct-feedthrough output after the inputs it depends
  on), exit initialisation mode, read every output again and propagate once more; then
  step (docs/cosim.md).
* Gauss-Seidel: the components step in the assembly's ``order``; just before a
  component's doStep its inputs are set from the current values of their sources (so
  a component later in the order sees outputs already updated in this step), and its
  outputs are read right after its doStep; after the last component has stepped, the
  outputs are propagated through the direct-feedthrough components in dependency order
  (set inputs, re-read outputs, no step), so every row is consistent at its time.
* Jacobi: every component's inputs are set from the values of the last exchange, all
  step, then all outputs are read (libcosim's convention: no re-read, so each
  feedthrough hop adds one step of delay). Links out of components whose outputs are values at
  t_{k+1} (plant, trajectory) add no delay; each hop out of a component with interval
  outputs (a controller) adds one step.
* Each step costs, per component, one fmi2SetReal (none without connected inputs), one
  fmi2DoStep and one fmi2GetReal (none when no output is connected or recorded), on
  preallocated ctypes arrays; values move through one float64 buffer holding every
  component's outputs, with preindexed ``take``.
* fmi2Warning goes on (logged, counted in :attr:`Outcome.warnings`). An fmi2Discard from
  doStep with fmi2Terminated true and no message at Error level or worse in that step
  means the FMU ended the simulation: the run stops cleanly with the rows reached
  (:attr:`Outcome.ended_by`). Any other status, and any Python-level failure, raises
  :class:`SimulationError`; every instance is released on every path.

Record
------
A structured array, fields ``time`` then ``component.output`` (in the order of the
assembly's ``[record]`` patterns; by default every output of every component in file
order), typed: Real float64, Integer and Enumeration int32, Boolean bool, String
unicode. Row k (k = 0 ... N-1) is at t_k: every output that is a value at an instant
(not in the FMU's quadfmu ``Timing`` annotation) holds its value at t_k, read
after step k-1 (after initialisation for k = 0); every interval output holds its value
read after step k, i.e. what describes [t_k, t_{k+1}). Row N is at t_N with the final
values and NaN in the interval columns. For a component with ``every = n > 1`` the
record shows what the exchange saw: its outputs change at its own steps and hold
between them (an instant output read after its step at k, a value at t_{k+n}, appears
from row k+1 on).

A failed run's :attr:`SimulationError.result` holds rows 0 ... k for a failure in step
k: row k carries the values at t_k and NaN interval columns (step k did not complete).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from orchestrator.cosim.assembly import Assembly, AssemblyError, CheckedAssembly, check_assembly
from orchestrator.cosim.fmu import (
    LOG_SEQ,
    FMUError,
    FMUFormatError,
    FMUInstance,
    StatusWarning,
    check_runnable,
    extract_fmu,
    format_failure,
    remove_extracted,
)
from orchestrator.cosim.graph import PortOp
from orchestrator.cosim.load import load_assembly

__all__ = [
    "CHUNK_ROWS",
    "PROCESS_STOP",
    "Interrupted",
    "Outcome",
    "RunOptions",
    "SimulationError",
    "StopFlag",
    "check_record_fits",
    "csv_bytes",
    "execute",
    "interrupt_on_signals",
    "prepare",
    "record_bytes",
    "record_dtype",
    "run",
    "simulate",
    "stop_on_signals",
]

_WARNING, _DISCARD = 1, 2

#: Rows per chunk of the record: the step loop fills a preallocated buffer of this many
#: rows (plus one carried over), which is handed to the sink when full.
CHUNK_ROWS = 4096


class StopFlag:
    """Asks a running :func:`execute` to stop at the next communication point.

    The step loop reads :attr:`signal` once per step; anything that sets it to a
    non-zero number (a signal handler, :func:`stop_on_signals`, another thread) makes
    the run stop cleanly before the next step, with the rows reached
    (:attr:`Outcome.interrupted`).
    """

    __slots__ = ("signal",)

    def __init__(self) -> None:
        self.signal = 0

    def __bool__(self) -> bool:
        return bool(self.signal)


def stop_on_signals(flag: StopFlag, signals=(signal.SIGINT, signal.SIGTERM),
                    on_second: Callable[[int], None] | None = None):
    """Install handlers that set ``flag`` on the first SIGINT or SIGTERM (a host's choice;
    no library call installs any).

    A Python signal handler runs in the main thread between bytecodes, so a signal that
    arrives while an FMU callback runs is seen after that call returns: no exception is
    raised inside an FMU (which pythonfmu would turn into fmi2Fatal). A second signal ends
    the process at once: ``on_second(signum)`` (e.g. finish a file), the extracted FMUs
    are removed, and ``os._exit(128 + signum)``, with no traceback. Outside the main
    thread nothing is installed. The previous handlers are restored on exit.
    """
    return _signal_handlers(flag, signals, on_second)


@contextmanager
def _signal_handlers(flag: StopFlag, signals, on_second, after_first=None):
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


def signal_name(signum: int) -> str:
    """``SIGINT``, ``SIGTERM`` ... for a signal number (the number itself if unknown)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


#: The flag :func:`execute` reads when it is given none. Nothing sets it unless a host
#: installs :func:`interrupt_on_signals` (the ``quadfmu`` verbs other than ``simulate``).
PROCESS_STOP = StopFlag()

#: Step loops running now in this process's main thread (see :func:`interrupt_on_signals`).
_RUNNING = [0]


class Interrupted(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error
    """A signal stopped the work (see :func:`interrupt_on_signals`).

    A ``BaseException``, like ``KeyboardInterrupt``, so that no ``except Exception``
    takes it for a failed run. :func:`run` raises it when its run was stopped.

    Attributes
    ----------
    signal : int
        The signal's number.
    time : float or None
        Simulation time of the run that was stopped, if one was.
    result : numpy.ndarray or None
        The rows that run recorded (:func:`run` only).
    """

    def __init__(self, signum: int, time: float | None = None, result=None):
        at = f" at t = {time!r} s" if time is not None else ""
        super().__init__(f"interrupted ({signal_name(signum)}){at}")
        self.signal = signum
        self.time = time
        self.result = result


@contextmanager
def interrupt_on_signals(signals=(signal.SIGINT, signal.SIGTERM),
                         on_second: Callable[[int], None] | None = None):
    """Turn the first SIGINT or SIGTERM into :class:`Interrupted`, never inside an FMU.

    For hosts that run many flights (the study verbs): the handler sets
    :data:`PROCESS_STOP`. When no step loop runs in the main thread it raises
    :class:`Interrupted` at once (a wait on Dask workers, a report being written); while
    one runs, raising would put the exception inside an FMU callback (which pythonfmu
    turns into fmi2Fatal), so the loop stops at its next step boundary, frees its
    instances and :func:`run` raises :class:`Interrupted`. A second signal ends the
    process at once as :func:`stop_on_signals` does. :data:`PROCESS_STOP` is cleared
    and the previous handlers restored on exit.
    """
    def raise_unless_running(signum):
        if not _RUNNING[0]:
            raise Interrupted(signum)

    try:
        with _signal_handlers(PROCESS_STOP, signals, on_second, raise_unless_running):
            yield PROCESS_STOP
    finally:
        PROCESS_STOP.signal = 0


class _SinkFailure(Exception):
    """The sink raised on the chunk whose first row is at ``time``."""

    def __init__(self, exc: Exception, time: float):
        super().__init__(str(exc))
        self.exc = exc
        self.time = time


class _Interrupted(Exception):
    """The stop flag was seen at a step boundary (row ``k`` taken)."""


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
        The structured record of the rows reached (see the module docstring).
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


@dataclass(frozen=True, init=False)
class RunOptions:
    """One run request: overrides applied to an assembly before a run (None: keep the
    assembly's).

    Attributes
    ----------
    params : Mapping[str, object] or None
        ``{"component.parameter": value}``.
    t_end, step : float or None
        End time and base communication step h, s.
    ordering : str or None
        ``"gauss-seidel"`` or ``"jacobi"``.
    fmu_dir : str or PathLike or None
        Folder of the FMU files.
    record : sequence of str or None
        Record patterns (``"plant.*"``, ``"position.T"``).
    progress : bool
        Show a tqdm bar on stderr.

    ``dt=`` is accepted as a deprecated alias of ``step=`` (DeprecationWarning), and so is
    the attribute ``.dt``.
    """

    params: Mapping[str, object] | None
    t_end: float | None
    step: float | None
    ordering: str | None
    fmu_dir: str | os.PathLike | None
    record: Sequence[str] | None
    progress: bool

    def __init__(self, params: Mapping[str, object] | None = None, t_end: float | None = None,
                 step: float | None = None, ordering: str | None = None,
                 fmu_dir: str | os.PathLike | None = None, record: Sequence[str] | None = None,
                 progress: bool = False, *, dt: float | None = None) -> None:
        step = step_alias(step, dt, "RunOptions")
        for name, value in (("params", params), ("t_end", t_end), ("step", step),
                            ("ordering", ordering), ("fmu_dir", fmu_dir), ("record", record),
                            ("progress", progress)):
            object.__setattr__(self, name, value)

    @property
    def dt(self) -> float | None:
        """Deprecated alias of :attr:`step`."""
        warnings.warn("RunOptions.dt is deprecated: use RunOptions.step", DeprecationWarning,
                      stacklevel=2)
        return self.step


def step_alias(step: float | None, dt: float | None, where: str) -> float | None:
    """``step``, or the deprecated ``dt`` given instead (a DeprecationWarning names ``where``).

    Raises
    ------
    TypeError
        When both are given with different values.
    """
    if dt is None:
        return step
    warnings.warn(f"{where}(dt=...) is deprecated: use step=", DeprecationWarning, stacklevel=3)
    if step is not None and step != dt:
        raise TypeError(f"{where}: step={step!r} and its deprecated alias dt={dt!r} differ")
    return dt


def prepare(assembly: Assembly | str | os.PathLike, options: RunOptions) -> CheckedAssembly:
    """Load (if a path), apply the overrides and check an assembly; nothing is instantiated.

    Each FMU must have a binary for this platform, and is unpacked (once per process,
    within the archive limits, docs/cosim.md): a broken archive is refused here, before
    any file of a run is written.

    Returns
    -------
    CheckedAssembly

    Raises
    ------
    AssemblyError
    """
    if not isinstance(assembly, Assembly):
        assembly = load_assembly(Path(assembly), fmu_dir=options.fmu_dir, check=False)
    elif options.fmu_dir is not None:
        assembly = assembly.with_fmu_dir(options.fmu_dir)
    if options.params:
        assembly = assembly.with_parameters(options.params)
    if options.t_end is not None or options.step is not None or options.ordering is not None:
        assembly = assembly.with_experiment(
            t_end=options.t_end, step=options.step, ordering=options.ordering
        )
    if options.record is not None:
        assembly = assembly.with_record(options.record)
    checked = check_assembly(assembly)
    for name, info in checked.infos.items():  # a library this machine can load, unpacked
        try:  # within the archive limits (once per process): refused before any run
            check_runnable(info)
            extract_fmu(info.path)
        except FMUFormatError as exc:
            raise AssemblyError(f"component {name!r}: {exc}") from None
    return checked


def run(
    assembly: Assembly | str | os.PathLike,
    params: Mapping[str, object] | None = None,
    t_end: float | None = None,
    step: float | None = None,
    ordering: str | None = None,
    fmu_dir: str | os.PathLike | None = None,
    record: Sequence[str] | None = None,
    progress: bool = False,
    *,
    stop: StopFlag | None = None,
    dt: float | None = None,
) -> np.ndarray:
    """Run an assembly and return its record.

    Parameters
    ----------
    assembly : Assembly, str or PathLike
        An assembly, or the path of an assembly file.
    params : Mapping[str, object], optional
        Parameter overrides, ``{"plant.m": 1.2}``.
    t_end, step : float, optional
        End time and base communication step h, s.
    ordering : {"gauss-seidel", "jacobi"}, optional
    fmu_dir : str or PathLike, optional
        Folder of the FMU files.
    record : sequence of str, optional
        Record patterns, replacing the assembly's.
    progress : bool
        Show a tqdm progress bar on stderr (updated every 1000 steps).
    stop : StopFlag, optional
        Read once per step (see :func:`execute`); a stopped run raises
        :class:`Interrupted`.

    Returns
    -------
    numpy.ndarray
        Structured array, fields ``time`` and ``component.output`` (module docstring).

    Raises
    ------
    AssemblyError
        Before any FMU is instantiated.
    SimulationError
        With ``.result`` holding the rows recorded so far.
    Interrupted
        When :data:`PROCESS_STOP` stopped the run (``.result``: the rows recorded): a
        record that ends early is never returned as if it were whole.

    ``dt=`` is a deprecated alias of ``step=`` (DeprecationWarning).
    """
    step = step_alias(step, dt, "run")
    options = RunOptions(params, t_end, step, ordering, fmu_dir, record, progress)
    return simulate(prepare(assembly, options), progress=progress, stop=stop)


def record_dtype(checked: CheckedAssembly, string_width: int = 1) -> np.dtype:
    """The structured dtype of a run's record: ``time`` then ``component.output``.

    Real outputs are float64, Integer and Enumeration int32, Boolean bool, String
    fixed-width unicode of ``string_width`` characters.
    """
    fields = [("time", np.float64)]
    for comp, out in checked.columns:
        kind = checked.type_of(comp, out)
        dtype = _DTYPES.get(kind, np.dtype(f"U{max(string_width, 1)}"))
        fields.append((f"{comp}.{out}", dtype))
    return np.dtype(fields)


_DTYPES = {"Real": np.dtype(np.float64), "Integer": np.dtype(np.int32),
           "Enumeration": np.dtype(np.int32), "Boolean": np.dtype(np.bool_)}


@dataclass(frozen=True)
class Outcome:
    """What a run gives besides raising: the record, the warnings, how it ended.

    Attributes
    ----------
    record : numpy.ndarray
        The structured record (module docstring).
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


class _Failure(Exception):
    """An FMI status other than OK or Warning in the hot loop (converted to SimulationError)."""

    def __init__(self, index: int, call: str, status: int):
        super().__init__(call)
        self.index = index
        self.call = call
        self.status = status


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, file=sys.stderr, unit="step", mininterval=0.5)


class _Layout:
    """Buffers and index arrays of one run (built before anything is instantiated).

    Real outputs live in one float64 buffer (the hot path); Integer, Enumeration,
    Boolean and String outputs in one Python list, :attr:`typed_values`.
    """

    def __init__(self, checked: CheckedAssembly):
        self.checked = checked
        names = checked.assembly.component_names
        self.real_outputs = {n: tuple(o for o in checked.outputs[n]
                                      if checked.type_of(n, o) == "Real") for n in names}
        self.typed_outputs = {n: tuple(o for o in checked.outputs[n]
                                       if checked.type_of(n, o) != "Real") for n in names}
        self.offsets, self.index = {}, {}
        self.typed_index: dict[tuple[str, str], int] = {}
        for name in names:
            self.offsets[name] = len(self.index)
            for out in self.real_outputs[name]:
                self.index[(name, out)] = len(self.index)
            for out in self.typed_outputs[name]:
                self.typed_index[(name, out)] = len(self.typed_index)
        total = len(self.index)
        self.buffer = (fmi2Real * max(total, 1))()
        self.values = np.ctypeslib.as_array(self.buffer)[:total]
        self.typed_values: list = [None] * len(self.typed_index)
        self.in_index = {
            name: np.array([self.index[(s, o)] for i, s, o in checked.sources[name]
                            if checked.type_of(name, i) == "Real"], dtype=np.intp)
            for name in names
        }
        self._columns(checked)
        self.dtype = record_dtype(checked)

    def _columns(self, checked: CheckedAssembly) -> None:
        real = [c for c in checked.columns if checked.type_of(*c) == "Real"]
        typed = [c for c in checked.columns if checked.type_of(*c) != "Real"]
        self.rec_index = np.array([self.index[c] for c in real], dtype=np.intp)
        self.typed_rec_index = tuple(self.typed_index[c] for c in typed)
        self.interval_cols = np.array(
            [1 + j for j, c in enumerate(real) if checked.is_interval(*c)], dtype=np.intp
        )
        self.block = min(CHUNK_ROWS, checked.n_steps)
        # rows base ... base + block (one carried over: its interval values come later)
        self.rec = np.empty((self.block + 1, 1 + len(real)), dtype=np.float64)
        self.base = 0
        self.typed_rows: list | None = [] if typed else None
        self.real_columns = tuple(f"{c}.{o}" for c, o in real)
        self.typed_columns = tuple(f"{c}.{o}" for c, o in typed)
        self.sink: Callable[[np.ndarray], None] | None = None
        self.keep = True
        self.chunks: list[np.ndarray] = []
        self.emitted = 0

    def output_array(self, name: str):
        """A ctypes view of the component's slice of the shared output buffer."""
        n = len(self.real_outputs[name])
        if not n:
            return None
        return (fmi2Real * n).from_buffer(self.buffer, self.offsets[name] * 8)

    def take_row(self, k: int) -> None:
        """Row k of the record from the current values (outside the hot loop)."""
        self.values.take(self.rec_index, None, self.rec[k - self.base, 1:], "clip")
        if self.typed_rows is not None:
            self.take_typed_row()

    def take_typed_row(self) -> None:
        """Append the typed columns' current values to :attr:`typed_rows`."""
        values = self.typed_values
        self.typed_rows.append([values[j] for j in self.typed_rec_index])

    def flush(self, rows: int) -> None:
        """Hand rows base ... rows-2 to the sink (their interval values are known) and
        carry row rows-1 over to the start of the buffer."""
        fill = rows - self.base
        if fill < 2:
            return
        self._emit(fill - 1, last=False)
        self.rec[0] = self.rec[fill - 1]
        if self.typed_rows is not None:
            del self.typed_rows[:fill - 1]
        self.base = rows - 1

    def finish(self, rows: int) -> None:
        """Hand the rows left (up to rows-1; the last row's interval columns NaN)."""
        fill = rows - self.base
        if fill > 0:
            self._emit(fill, last=True)
            self.base = rows
            if self.typed_rows is not None:
                self.typed_rows.clear()

    def _emit(self, n: int, last: bool) -> None:
        checked = self.checked
        rec = self.rec[:n].copy()
        rec[:, 0] = checked.t_start + np.arange(self.base, self.base + n,
                                                dtype=np.float64) * checked.step
        ic = self.interval_cols
        if len(ic):
            rec[:n - 1, ic] = self.rec[1:n, ic]
            rec[n - 1, ic] = np.nan if last else self.rec[n, ic]
        if self.typed_rows is None:
            chunk = rec.view(self.dtype).reshape(n)
        else:
            chunk = self._typed_chunk(rec, self.typed_rows[:n])
        self.emitted += n
        if self.sink is not None:
            try:
                self.sink(chunk)
            except Exception as exc:  # a full disk, a closed file: not the FMUs' doing
                at = getattr(exc, "time", None)  # a CSVStream says which row it stopped at
                raise _SinkFailure(exc, float(chunk["time"][0]) if at is None else at) from exc
        if self.keep:
            self.chunks.append(chunk)

    def result(self) -> np.ndarray:
        """The rows handed so far, as one structured array (empty when not kept)."""
        if not self.keep or not self.chunks:
            return np.empty(0, dtype=self.dtype)
        if len(self.chunks) == 1:
            return self.chunks[0]
        if self.typed_rows is not None:
            width = max(max((c.dtype[n].itemsize // 4 for n in self.typed_columns
                             if c.dtype[n].kind == "U"), default=1) for c in self.chunks)
            dtype = record_dtype(self.checked, width)
            return np.concatenate([c.astype(dtype) for c in self.chunks])
        return np.concatenate(self.chunks)

    def _typed_chunk(self, rec: np.ndarray, typed: list) -> np.ndarray:
        rows = len(rec)
        strings = [len(v) for row in typed for v in row if isinstance(v, str)]
        dtype = record_dtype(self.checked, max(strings, default=1))
        out = np.empty(rows, dtype=dtype)
        out["time"] = rec[:, 0]
        for j, name in enumerate(self.real_columns, start=1):
            out[name] = rec[:, j]
        for j, name in enumerate(self.typed_columns):
            out[name] = [row[j] for row in typed]
        return out


class _Step(NamedTuple):
    """One component's calls in one step (unpacked as a tuple in the hot loop)."""

    comp: int
    n_in: int
    in_vr: object
    in_arr: object
    in_idx: np.ndarray
    in_view: np.ndarray
    set_real: object
    do_step: object
    step: float
    get_real: object
    n_out: int
    out_vr: object
    out_arr: object
    index: int


class _Get(NamedTuple):
    """One component's output read after a Jacobi step."""

    comp: int
    get_real: object
    n_out: int
    out_vr: object
    out_arr: object
    index: int


class _TypedIO:
    """A component's connected typed inputs and read typed outputs (slow path)."""

    __slots__ = ("_in", "_in_src", "_out", "_out_dst", "_values")

    def __init__(self, inst: FMUInstance, layout: _Layout, checked: CheckedAssembly):
        name = inst.name
        ins = [(i, s, o) for i, s, o in checked.sources[name]
               if checked.type_of(name, i) != "Real"]
        outs = layout.typed_outputs[name]
        self._values = layout.typed_values
        self._in = inst.typed_ports([i for i, _, _ in ins]) if ins else None
        self._in_src = [layout.typed_index[(s, o)] for _, s, o in ins]
        self._out = inst.typed_ports(outs) if outs else None
        self._out_dst = [layout.typed_index[(name, o)] for o in outs]

    @property
    def has_inputs(self) -> bool:
        """Whether the component has connected typed inputs."""
        return self._in is not None

    @property
    def has_outputs(self) -> bool:
        """Whether the component has typed outputs that are read."""
        return self._out is not None

    @classmethod
    def make(cls, inst, layout, checked) -> _TypedIO | None:
        """None for a component that exchanges and records Real values only."""
        io = cls(inst, layout, checked)
        return io if io._in is not None or io._out is not None else None

    def wrap_set(self, set_real, n_real: int):
        """``fmi2SetReal`` followed by the typed sets, with fmi2SetReal's signature (for
        the step loop: a component with typed inputs costs no test there)."""

        def set_all(component, vr, _n, array):
            status = set_real(component, vr, n_real, array) if n_real else 0
            if status > _WARNING:
                return status
            self.set(None)
            return status

        return set_all

    def wrap_get(self, get_real, n_real: int):
        """``fmi2GetReal`` followed by the typed gets (see :meth:`wrap_set`)."""

        def get_all(component, vr, _n, array):
            status = get_real(component, vr, n_real, array) if n_real else 0
            if status > _WARNING:
                return status
            self.get(None)
            return status

        return get_all

    def set(self, time: float | None) -> None:
        """Set the typed inputs from the current values of their sources."""
        if self._in is not None:
            values = self._values
            self._in.set([values[j] for j in self._in_src], time)

    def get(self, time: float | None) -> None:
        """Read the typed outputs into the shared list."""
        if self._out is not None:
            values = self._values
            for j, value in zip(self._out_dst, self._out.get(time), strict=True):
                values[j] = value


class _Propagation:
    """Set inputs and re-read outputs in dependency order, without stepping."""

    def __init__(self, ops: Sequence[PortOp], instances: Mapping[str, FMUInstance],
                 layout: _Layout, checked: CheckedAssembly):
        self.calls = [self._compile(op, instances[op.component], layout, checked)
                      for op in ops]

    @staticmethod
    def _compile(op: PortOp, inst: FMUInstance, layout: _Layout, checked: CheckedAssembly):
        name = op.component
        real = [n for n in op.names if checked.type_of(name, n) == "Real"]
        typed = [n for n in op.names if checked.type_of(name, n) != "Real"]
        sources = {i: (s, o) for i, s, o in checked.sources[name]}
        if op.kind == "set":
            idx = np.array([layout.index[sources[i]] for i in real], dtype=np.intp)
            typed_idx = [layout.typed_index[sources[i]] for i in typed]
        else:
            idx = np.array([layout.index[(name, o)] for o in real], dtype=np.intp)
            typed_idx = [layout.typed_index[(name, o)] for o in typed]
        vr = (fmi2ValueReference * max(len(real), 1))(
            *[checked.infos[name].variables[n].value_reference for n in real])
        array = (fmi2Real * max(len(real), 1))()
        ports = inst.typed_ports(typed) if typed else None
        view = np.ctypeslib.as_array(array)[:len(real)]
        return (op.kind, inst, len(real), vr, array, view, idx, ports, typed_idx)

    def __call__(self, time: float, layout: _Layout) -> None:
        values, typed_values = layout.values, layout.typed_values
        for kind, inst, n, vr, array, view, idx, ports, typed_idx in self.calls:
            if kind == "set":
                if n:
                    values.take(idx, None, view, "clip")
                    inst.check("fmi2SetReal", inst.set_real(inst.component, vr, n, array), time)
                if ports is not None:
                    ports.set([typed_values[j] for j in typed_idx], time)
            else:
                if n:
                    inst.check("fmi2GetReal", inst.get_real(inst.component, vr, n, array), time)
                    values[idx] = view
                if ports is not None:
                    for j, value in zip(typed_idx, ports.get(time), strict=True):
                        typed_values[j] = value


class _Where:
    """Where a run is, for the messages of failures outside the FMI calls."""

    __slots__ = ("call", "component", "k", "rows", "time")

    def __init__(self, t0: float):
        self.component: str | None = None
        self.call = "instantiation"
        self.time = t0
        self.rows = 0
        self.k = 0


def simulate(checked: CheckedAssembly, progress: bool = False,
             stop: StopFlag | None = None) -> np.ndarray:
    """Run a checked assembly and return its whole record (see :func:`execute`); raises
    :class:`Interrupted` when ``stop`` stopped it."""
    outcome = execute(checked, progress, stop=stop)
    if outcome.interrupted:
        raise Interrupted(outcome.interrupted, outcome.ended_at, outcome.record)
    return outcome.record


def record_bytes(checked: CheckedAssembly) -> int:
    """Bytes of a run's record held in memory (float64 and int32 columns; strings count
    8 bytes)."""
    width = sum(8 if checked.type_of(*c) not in ("Integer", "Enumeration", "Boolean")
                else 4 for c in checked.columns) + 8
    return width * (checked.n_steps + 1)


def csv_bytes(checked: CheckedAssembly) -> int:
    """An upper estimate of ``result.csv``'s size: 25 bytes a value (``%.17g`` and a
    comma), plus the header."""
    header = sum(len(f"{c}.{o}") + 1 for c, o in checked.columns) + 5
    return header + 25 * (len(checked.columns) + 1) * (checked.n_steps + 1)


def _available_memory() -> int | None:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_record_fits(checked: CheckedAssembly, folder: str | os.PathLike | None = None,
                      keep: bool = True) -> None:
    """Refuse, before anything is instantiated, a run whose record would not fit.

    Parameters
    ----------
    checked : CheckedAssembly
    folder : str or PathLike, optional
        Where ``result.csv`` is streamed: its estimate (:func:`csv_bytes`) must fit on
        that file system's free space.
    keep : bool
        Whether the whole record is kept in memory (:func:`record_bytes` must fit in the
        memory available).

    Raises
    ------
    AssemblyError
        With the estimate, the room there is and the rule.
    """
    rows, cols = checked.n_steps + 1, len(checked.columns) + 1
    span = f"{checked.t_end - checked.t_start!r} s at step {checked.step!r} s"
    if folder is not None:
        need = csv_bytes(checked)
        free = shutil.disk_usage(folder).free
        if need > free:
            raise AssemblyError(
                f"the run ({span}: {rows} rows x {cols} columns) would write about "
                f"{_gib(need)} of result.csv, more than the {_gib(free)} free on {folder}; "
                "a run's record must fit on its output folder: shorten t_end, record fewer "
                "signals or write elsewhere")
    if keep:
        need = record_bytes(checked)
        avail = _available_memory()
        if avail is not None and need > avail:
            raise AssemblyError(
                f"the run ({span}: {rows} rows x {cols} columns) would hold a record of "
                f"{_gib(need)} in memory, more than the {_gib(avail)} available; the "
                "in-memory record must fit in memory: stream it (execute(..., sink=..., "
                "keep=False); quadfmu simulate does), shorten t_end or record fewer signals")


def execute(checked: CheckedAssembly, progress: bool = False, stop: StopFlag | None = None,
            sink: Callable[[np.ndarray], None] | None = None, keep: bool = True) -> Outcome:
    """Run a checked assembly (see the module docstring for the timing).

    Parameters
    ----------
    checked : CheckedAssembly
        From :func:`orchestrator.cosim.assembly.check_assembly` or :func:`prepare`.
    progress : bool
        Show a tqdm bar on stderr.
    stop : StopFlag, optional
        Read once per step: once set, the run stops at the next communication point with
        the rows reached (:attr:`Outcome.interrupted`). No signal handler is installed
        here (see :func:`stop_on_signals`). Default: :data:`PROCESS_STOP`.
    sink : callable, optional
        Called with each chunk of the record (a structured array of consecutive rows,
        at most :data:`CHUNK_ROWS`; the interval columns already shifted) as it fills,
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
    layout = _Layout(checked)
    layout.sink, layout.keep = sink, keep
    stop = stop if stop is not None else PROCESS_STOP
    where = _Where(checked.t_start)
    instances: dict[str, FMUInstance] = {}
    main = threading.current_thread() is threading.main_thread()
    _RUNNING[0] += main
    try:
        with ExitStack() as stack:
            for comp in checked.assembly.components:
                where.component = comp.name
                instances[comp.name] = stack.enter_context(_instance(comp.name, checked, layout))
            _initialise(checked, layout, instances, where)
            where.component, where.call = None, "step"
            ended = _step_all(checked, layout, instances, where, progress, stop)
            layout.finish(where.rows)
    except FMUError as exc:
        raise _simulation_error(layout, where.rows, exc, checked.t_start) from exc
    except _SinkFailure as exc:
        raise _sink_failure(layout, where, exc) from exc.exc
    except Exception as exc:
        raise _python_failure(layout, where, checked, exc) from exc
    finally:
        _RUNNING[0] -= main
    warnings = tuple(w for inst in instances.values() for w in inst.warnings)
    record = layout.result()
    rows = layout.emitted
    if ended is None:
        return Outcome(record, warnings, rows=rows)
    name, time = ended
    if not name:
        return Outcome(record, warnings, None, time, "", interrupted=stop.signal, rows=rows)
    return Outcome(record, warnings, name, time, instances[name].reason(), rows=rows)


def _instance(name: str, checked: CheckedAssembly, layout: _Layout) -> FMUInstance:
    real_in = [i for i, _, _ in checked.sources[name] if checked.type_of(name, i) == "Real"]
    return FMUInstance(name, checked.infos[name], inputs=real_in,
                       outputs=layout.real_outputs[name],
                       output_array=layout.output_array(name))


def _read_all(checked, layout, instances, where, time) -> None:
    for name in checked.order:
        where.component, where.call = name, "get"
        inst = instances[name]
        inst.get_outputs(time)
        typed = _TypedIO.make(inst, layout, checked)
        if typed is not None:
            typed.get(time)


def _initialise(checked: CheckedAssembly, layout: _Layout,
                instances: Mapping[str, FMUInstance], where: _Where) -> None:
    """Start values, initialisation mode, propagation, exit, read and propagate again."""
    t0 = checked.t_start
    propagate = _Propagation(checked.init_propagation, instances, layout, checked)
    for phase in ("setup", "parameters", "enter"):
        for name in checked.order:
            where.component, where.call = name, phase
            inst = instances[name]
            if phase == "setup":
                inst.setup_experiment(t0, checked.t_end)
            elif phase == "parameters":
                inst.set_parameters(checked.parameters[name])
            else:
                inst.enter_initialization_mode()
    _read_all(checked, layout, instances, where, t0)
    where.component, where.call = None, "propagation"
    propagate(t0, layout)
    for name in checked.order:
        where.component, where.call = name, "exit"
        instances[name].exit_initialization_mode()
    _read_all(checked, layout, instances, where, t0)
    where.component, where.call = None, "propagation"
    propagate(t0, layout)


def _plans(checked: CheckedAssembly, layout: _Layout, instances: Mapping[str, FMUInstance]):
    """Per phase k % period: the components that step, and their reads (for Jacobi)."""
    every = {c.name: c.every for c in checked.assembly.components}
    period = math.lcm(*every.values())
    steps = []
    for i, name in enumerate(checked.order):
        inst = instances[name]
        n_in, set_real, n_out, get_real = inst.n_in, inst.set_real, inst.n_out, inst.get_real
        typed = _TypedIO.make(inst, layout, checked)
        if typed is not None and typed.has_inputs:
            n_in, set_real = 1, typed.wrap_set(set_real, inst.n_in)
        if typed is not None and typed.has_outputs:
            n_out, get_real = 1, typed.wrap_get(get_real, inst.n_out)
        steps.append(_Step(
            inst.component, n_in, inst.in_vr, inst.in_array, layout.in_index[name],
            inst.in_values, set_real, inst.do_step_raw, every[name] * checked.step,
            get_real, n_out, inst.out_vr, inst.out_array, i,
        ))
    plans = tuple(
        tuple(e for e in steps if phase % every[checked.order[e.index]] == 0)
        for phase in range(period)
    )
    gets = tuple(
        tuple(_Get(e.comp, e.get_real, e.n_out, e.out_vr, e.out_arr, e.index)
              for e in plan if e.n_out)
        for plan in plans
    )
    return period, plans, gets


def _step_all(checked, layout, instances, where, progress, stop) -> tuple[str, float] | None:
    """Step from t_0 to t_N; returns (component, time) if an FMU ended the simulation,
    ("", time) if the stop flag was seen at time."""
    order = checked.order
    n_steps = checked.n_steps
    period, plans, gets = _plans(checked, layout, instances)
    step_propagation = None
    if checked.step_propagation and checked.ordering != "jacobi":
        step_propagation = _Propagation(checked.step_propagation, instances, layout, checked)
    statuses = _Statuses([instances[n] for n in order])
    loop = _jacobi_loop if checked.ordering == "jacobi" else _gauss_seidel_loop
    bar = _progress_bar(n_steps, progress)
    block = layout.block
    try:
        for k0 in range(0, n_steps, block):
            k1 = min(k0 + block, n_steps)
            loop(k0, k1, checked, layout, plans, gets, period, statuses, step_propagation,
                 where, stop)
            layout.flush(k1)
            if bar is not None:
                bar.update(k1 - k0)
    except _Interrupted:
        return "", checked.t_start + where.k * checked.step
    except FMUError as exc:  # from a typed set or get in the loop: give it its time
        if exc.time is None:
            exc.time = checked.t_start + where.k * checked.step
        raise
    except _Failure as failure:
        # inside the `with`: the instance learns of Error/Fatal before it is freed
        inst = instances[order[failure.index]]
        time = checked.t_start + where.k * checked.step
        if statuses.ended(failure, inst):
            return inst.name, time
        raise inst.error(failure.call, failure.status, time) from None
    finally:
        if bar is not None:
            bar.close()
    layout.take_row(n_steps)
    where.rows = n_steps + 1
    return None


class _Statuses:
    """What a status other than OK does in the hot loop: Warning goes on, the rest stops."""

    def __init__(self, instances: Sequence[FMUInstance]):
        self.instances = instances
        self.mark = 0  # LOG_SEQ before the step being run

    def __call__(self, index: int, call: str, status: int, time: float) -> None:
        if status == _WARNING:
            self.instances[index].note_warning(call, time)
            return
        raise _Failure(index, call, status)

    def ended(self, failure: _Failure, inst: FMUInstance) -> bool:
        """Whether a doStep's Discard means the FMU ended the simulation itself:
        fmi2Terminated true and nothing logged at Error level or worse in that step."""
        if failure.call != "fmi2DoStep" or failure.status != _DISCARD:
            return False
        if inst.logged_errors_since(self.mark):
            return False
        return inst.terminated()


def _gauss_seidel_loop(k0, k1, checked, layout, plans, gets, period, on_status, propagate,
                       where, stop) -> None:
    vtake = layout.values.take
    rec_rows = layout.rec[:, 1:]
    base = layout.base
    rec_index = layout.rec_index
    typed_row = layout.take_typed_row if layout.typed_rows is not None else None
    t0, h = checked.t_start, checked.step
    log_seq = LOG_SEQ
    k = k0
    try:
        for k in range(k0, k1):
            vtake(rec_index, None, rec_rows[k - base], "clip")
            if typed_row is not None:
                typed_row()
            if stop.signal:  # a step boundary: row k (values at t_k) is the last
                raise _Interrupted
            on_status.mark = log_seq[0]
            t = t0 + k * h
            for (comp, n_in, in_vr, in_arr, in_idx, in_view, set_real, do_step, step,
                 get_real, n_out, out_vr, out_arr, i) in plans[k % period]:
                if n_in:
                    vtake(in_idx, None, in_view, "clip")
                    status = set_real(comp, in_vr, n_in, in_arr)
                    if status:
                        on_status(i, "fmi2SetReal", status, t)
                status = do_step(comp, t, step, 1)
                if status:
                    on_status(i, "fmi2DoStep", status, t)
                if n_out:
                    status = get_real(comp, out_vr, n_out, out_arr)
                    if status:
                        on_status(i, "fmi2GetReal", status, t)
            if propagate is not None:
                propagate(t + h, layout)
    finally:
        where.k, where.rows = k, k + 1


def _jacobi_loop(k0, k1, checked, layout, plans, gets, period, on_status, propagate,
                 where, stop) -> None:
    vtake = layout.values.take
    rec_rows = layout.rec[:, 1:]
    base = layout.base
    rec_index = layout.rec_index
    typed_row = layout.take_typed_row if layout.typed_rows is not None else None
    t0, h = checked.t_start, checked.step
    log_seq = LOG_SEQ
    k = k0
    try:
        for k in range(k0, k1):
            vtake(rec_index, None, rec_rows[k - base], "clip")
            if typed_row is not None:
                typed_row()
            if stop.signal:  # a step boundary: row k (values at t_k) is the last
                raise _Interrupted
            on_status.mark = log_seq[0]
            t = t0 + k * h
            phase = k % period
            for (comp, n_in, in_vr, in_arr, in_idx, in_view, set_real, do_step, step,
                 _g, _no, _ovr, _oarr, i) in plans[phase]:
                if n_in:
                    vtake(in_idx, None, in_view, "clip")
                    status = set_real(comp, in_vr, n_in, in_arr)
                    if status:
                        on_status(i, "fmi2SetReal", status, t)
                status = do_step(comp, t, step, 1)
                if status:
                    on_status(i, "fmi2DoStep", status, t)
            for comp, get_real, n_out, out_vr, out_arr, i in gets[phase]:
                status = get_real(comp, out_vr, n_out, out_arr)
                if status:
                    on_status(i, "fmi2GetReal", status, t)
    finally:
        where.k, where.rows = k, k + 1


def _finished(layout: _Layout, rows: int) -> np.ndarray:
    """Hand the rows left to the sink (or, if the sink fails, keep them only)."""
    try:
        layout.finish(rows)
    except Exception:
        layout.sink = None
        layout.finish(rows)
    return layout.result()


def _python_failure(layout: _Layout, where: _Where, checked: CheckedAssembly,
                    exc: Exception) -> SimulationError:
    in_loop = where.call == "step"
    time = checked.t_start + where.k * checked.step if in_loop else where.time
    reason = f"{type(exc).__name__}: {exc}"
    message = format_failure(where.component or "master", f"master ({where.call})", None,
                             time, None, reason)
    return SimulationError(message, _finished(layout, where.rows), where.component,
                           where.call, time, None, reason)


def _sink_failure(layout: _Layout, where: _Where, exc: _SinkFailure) -> SimulationError:
    error = exc.exc
    if isinstance(error, OSError) and error.filename:  # name the file, not just the errno
        reason = f"{error.strerror or error}: {error.filename}"
        rows = "writing the rows from"
    else:
        reason = f"{type(error).__name__}: {error}"
        rows = "on the chunk of rows that starts at"
    message = f"the record's sink failed {rows} t = {exc.time!r} s, and the run ended: {reason}"
    return SimulationError(message, _finished(layout, where.rows), None, "sink", exc.time,
                           None, reason)


def _simulation_error(
    layout: _Layout, rows: int, exc: FMUError, t_start: float
) -> SimulationError:
    time = t_start if exc.time is None else exc.time
    message = format_failure(exc.component, exc.call, exc.status, time, exc.variable,
                             exc.reason)
    return SimulationError(
        message,
        _finished(layout, rows),
        component=exc.component,
        call=exc.call,
        time=time,
        variable=exc.variable,
        reason=exc.reason,
    )

"""One live instance of an FMI 2.0 co-simulation FMU, and its typed ports.

:class:`FMUInstance` is used as a context manager: it extracts the FMU once per process
(:func:`~orchestrator.cosim.description.extraction.extract_fmu`), instantiates it with
the process's log trampoline (:mod:`orchestrator.cosim.registry`; the FMU's own messages
are kept, so errors can quote its reason), preallocates ctypes ``fmi2Real`` arrays and
value references for the inputs and outputs it exchanges, and releases the instance on
every exit path, errors included (docs/tools.md, Instance release): terminate and free;
after fmi2Error free only; after fmi2Fatal no call at all. The library handle is always
released.

What an algorithm uses is narrow: the checked life-cycle calls, and :meth:`~FMUInstance.
hot_calls`, the prepared ctypes calls of the hot loop (:class:`HotCalls`: bound
``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` and the preallocated arrays; fmpy's own
wrappers build ctypes arrays on every call).
"""

from __future__ import annotations

import ctypes
import logging
import math
import sys
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2Real,
    fmi2ValueReference,
)

from orchestrator.cosim.description.extraction import extract_fmu
from orchestrator.cosim.description.model import FMUFormatError, FMUInfo, Variable
from orchestrator.cosim.description.pythonfmu import (
    dedupe_sys_path,
    remember_library,
    resource_location,
)
from orchestrator.cosim.registry import ABANDONED, DISPATCH_LOG, LOG_IDS, LOG_SINKS
from orchestrator.cosim.status import TERMINATED_KIND, LogMessage, Status, status_name

__all__ = ["FMUError", "FMUFormatError", "FMUInstance", "HotCalls", "LogMessage",
           "StatusWarning", "TypedPorts", "coerce_value", "format_failure"]

_logger = logging.getLogger("orchestrator.cosim")

WARNING, ERROR, FATAL = Status.WARNING, Status.ERROR, Status.FATAL


class FMUError(RuntimeError):
    """An FMI call that did not return fmi2OK, or an instance that could not be made.

    Parameters
    ----------
    component : str
        Instance (component) name.
    call : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : int or None
        The fmi2Status returned, None when the call raised or returned nothing.
    time : float or None
        Simulation time of the call, when meaningful.
    variable : str or None
        The variable concerned, when known.
    reason : str
        The FMU's logged messages (or the Python error), possibly empty.
    """

    def __init__(
        self,
        component: str,
        call: str,
        status: int | None = None,
        time: float | None = None,
        variable: str | None = None,
        reason: str = "",
    ):
        self.component = component
        self.call = call
        self.status = status
        self.time = time
        self.variable = variable
        self.reason = reason
        super().__init__(format_failure(component, call, status, time, variable, reason))


def format_failure(
    component: str,
    call: str,
    status: int | None,
    time: float | None,
    variable: str | None,
    reason: str,
) -> str:
    """Build the one-paragraph message of a failed FMI call.

    Returns
    -------
    str
        E.g. ``component 'plant': fmi2DoStep returned Discard at t = 0.3 s: <reason>``.
    """
    parts = [f"component {component!r}: {call}"]
    if variable:
        parts.append(f" (variable {variable!r})")
    parts.append(" failed" if status is None else f" returned {status_name(status)}")
    if time is not None:
        parts.append(f" at t = {time!r} s")
    text = "".join(parts)
    reason = reason.strip()
    return f"{text}: {reason}" if reason else f"{text} (the FMU logged no reason)"

def coerce_value(variable: Variable, value: object) -> float | int | bool | str:
    """Check and convert a value for a variable of the given FMI type.

    Parameters
    ----------
    variable : Variable
    value : object
        A Python bool, int, float or str.

    Returns
    -------
    float, int, bool or str
        ``float`` for Real, ``int`` for Integer and Enumeration, ``bool`` for Boolean,
        ``str`` for String.

    Raises
    ------
    TypeError
        If the value does not fit the type (e.g. 1.5 for an Integer, a bool for a Real).
    """
    kind = variable.type
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise TypeError(f"{variable.name!r} is Real, got {value!r}")
        return float(value)
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise TypeError(f"{variable.name!r} is {kind}, got {value!r}")
        if not (math.isfinite(float(value)) and float(value).is_integer()):
            raise TypeError(f"{variable.name!r} is {kind}, got the non-integer {value!r}")
        result = int(value)
        if not -(2**31) <= result < 2**31:
            raise TypeError(f"{variable.name!r} is {kind}, {value!r} exceeds 32 bits")
        return result
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise TypeError(f"{variable.name!r} is Boolean, got {value!r}")
    if kind == "String":
        if not isinstance(value, str):
            raise TypeError(f"{variable.name!r} is String, got {value!r}")
        return value
    raise TypeError(f"{variable.name!r} has the unsupported type {kind}")


@dataclass(frozen=True)
class StatusWarning:
    """An fmi2Warning returned by an FMU: the run went on.

    Attributes
    ----------
    component, call : str
    time : float or None
    variable : str or None
    reason : str
        The FMU's latest logged messages.
    """

    component: str
    call: str
    time: float | None
    variable: str | None
    reason: str

    def __str__(self) -> str:
        return format_failure(self.component, self.call, WARNING, self.time, self.variable,
                              self.reason)


#: FMI type -> (name of the get and set functions' suffix, ctypes element type).
_TYPED_CALLS = {
    "Integer": ("Integer", ctypes.c_int),
    "Enumeration": ("Integer", ctypes.c_int),
    "Boolean": ("Boolean", ctypes.c_int),
    "String": ("String", ctypes.c_char_p),
}


class TypedPorts:
    """Integer, Enumeration, Boolean and String variables of one instance, read or set
    together: one fmi2Get/Set call per FMI type (a slow path beside the Real arrays).

    Values are Python ints (Integer, Enumeration), bools and strs, in the order of
    ``names``.
    """

    __slots__ = ("_groups", "_instance", "names")

    def __init__(self, instance: FMUInstance, names: Sequence[str]):
        self._instance = instance
        self.names = tuple(names)
        groups: dict[str, list[int]] = {}
        for position, name in enumerate(self.names):
            var = instance.info.variables[name]
            if var.type not in _TYPED_CALLS:
                raise ValueError(f"{instance.name}: {name!r} is {var.type}, not a typed port")
            groups.setdefault(_TYPED_CALLS[var.type][0], []).append(position)
        self._groups = []
        for suffix, positions in groups.items():
            ctype = _TYPED_CALLS["String" if suffix == "String" else "Integer"][1]
            vrs = [instance.info.variables[self.names[p]].value_reference for p in positions]
            vr = (fmi2ValueReference * len(vrs))(*vrs)
            self._groups.append((suffix, positions, vr, (ctype * len(vrs))()))

    def get(self, time: float | None = None) -> list:
        """Read the variables; returns their values in the order of :attr:`names`."""
        inst = self._instance
        dll = inst.library()
        values: list = [None] * len(self.names)
        for suffix, positions, vr, array in self._groups:
            call = f"fmi2Get{suffix}"
            inst.check(call, getattr(dll, call)(inst.component, vr, len(positions), array),
                        time)
            for j, p in enumerate(positions):
                raw = array[j]
                if suffix == "String":
                    values[p] = (raw or b"").decode("utf-8", "replace")
                elif suffix == "Boolean":
                    values[p] = bool(raw)
                else:
                    values[p] = int(raw)
        return values

    def set(self, values: Sequence, time: float | None = None) -> None:
        """Set the variables to ``values`` (in the order of :attr:`names`)."""
        inst = self._instance
        dll = inst.library()
        for suffix, positions, vr, array in self._groups:
            for j, p in enumerate(positions):
                value = values[p]
                array[j] = str(value).encode("utf-8") if suffix == "String" else int(value)
            call = f"fmi2Set{suffix}"
            inst.check(call, getattr(dll, call)(inst.component, vr, len(positions), array),
                        time, self.names[positions[0]] if len(positions) == 1 else None)


class HotCalls(NamedTuple):
    """An instance's prepared ctypes calls for a hot loop (:meth:`FMUInstance.hot_calls`).

    The functions return the fmi2Status and raise nothing; ``set_real(component, in_vr,
    n_in, in_array)`` passes ``in_values`` (a float64 view on ``in_array``),
    ``get_real(component, out_vr, n_out, out_array)`` fills ``out_array``,
    ``do_step(component, t, h, 1)`` steps.
    """

    component: int
    n_in: int
    in_vr: ctypes.Array
    in_array: ctypes.Array
    in_values: np.ndarray
    set_real: object
    do_step: object
    n_out: int
    out_vr: ctypes.Array
    out_array: ctypes.Array
    get_real: object


class FMUInstance:
    """One instance of a co-simulation FMU, with preallocated exchange arrays.

    Use it as a context manager: ``__enter__`` instantiates (nothing happens before),
    ``__exit__`` releases it on every path (:meth:`close`: terminate and free; after
    fmi2Error only free; after fmi2Fatal nothing, as FMI 2.0 demands).

    Parameters
    ----------
    name : str
        Instance name (the assembly's component name); quoted in errors.
    info : FMUInfo
        From :func:`fmu_info`.
    inputs : sequence of str
        Real inputs that the master sets, in the order of :attr:`in_values`.
    outputs : sequence of str
        Real outputs that the master reads, in the order of :attr:`out_values`.
    output_array : ctypes array of fmi2Real, optional
        Where :meth:`get_outputs` (and the raw ``fmi2GetReal``) write the outputs, e.g.
        a slice of one buffer shared by all instances; by default a fresh array.
    log_limit : int
        How many of the FMU's latest log messages to keep.

    Attributes
    ----------
    in_vr, out_vr : ctypes arrays of fmi2ValueReference
    in_array, out_array : ctypes arrays of fmi2Real
    in_values, out_values : numpy.ndarray
        float64 views on ``in_array`` and ``out_array`` (writing ``in_values`` fills the
        array that :meth:`set_inputs` passes to the FMU).
    n_in, n_out : int
    component : int
        The fmi2Component handle (after instantiation).
    set_real, get_real, do_step_raw : ctypes function pointers
        ``fmi2SetReal``, ``fmi2GetReal`` and ``fmi2DoStep`` of this FMU's library, for
        a hot loop; they return the fmi2Status and raise nothing.
    messages : collections.deque of LogMessage
    """

    def __init__(
        self,
        name: str,
        info: FMUInfo,
        inputs: Sequence[str] = (),
        outputs: Sequence[str] = (),
        output_array: ctypes.Array | None = None,
        log_limit: int = 200,
    ):
        self.name = name
        self.info = info
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        for names, causality in ((self.inputs, "input"), (self.outputs, "output")):
            for var_name in names:
                var = info.variables.get(var_name)
                if var is None or var.causality != causality or var.type != "Real":
                    raise ValueError(f"{name}: {var_name!r} is not a Real {causality}")
        self.n_in = len(self.inputs)
        self.n_out = len(self.outputs)
        self.in_vr = self._vrs(self.inputs)
        self.out_vr = self._vrs(self.outputs)
        self.in_array = (fmi2Real * max(self.n_in, 1))()
        if output_array is None:
            output_array = (fmi2Real * max(self.n_out, 1))()
        elif len(output_array) < self.n_out:
            raise ValueError(f"{name}: output_array holds fewer than {self.n_out} values")
        self.out_array = output_array
        self.in_values = np.ctypeslib.as_array(self.in_array)[: self.n_in]
        self.out_values = np.ctypeslib.as_array(self.out_array)[: self.n_out]
        self.messages: deque[LogMessage] = deque(maxlen=log_limit)
        self.component: int | None = None
        self._slave: FMU2Slave | None = None
        self._callbacks: fmi2CallbackFunctions | None = None
        self._log_id = 0
        self._initialised = False
        self._last_bad_status = 0  # worst of Error (3) and Fatal (4) returned so far
        self.set_real = self.get_real = self.do_step_raw = None
        self.warnings: list[StatusWarning] = []

    def _vrs(self, names: Sequence[str]) -> ctypes.Array:
        vrs = [self.info.variables[n].value_reference for n in names]
        return (fmi2ValueReference * max(len(vrs), 1))(*vrs)

    # -- life cycle ------------------------------------------------------------------

    def __enter__(self) -> FMUInstance:
        try:
            self.instantiate()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def instantiate(self) -> None:
        """Extract (once per process), load the library and call fmi2Instantiate.

        Raises
        ------
        FMUError
            If the library cannot be loaded or fmi2Instantiate returns NULL.
        """
        if self._slave is not None:
            raise RuntimeError(f"{self.name}: already instantiated")
        from fmpy.logging import addLoggerProxy

        try:
            folder = extract_fmu(self.info.path)
            self._slave = FMU2Slave(
                guid=self.info.guid,
                unzipDirectory=str(folder),
                modelIdentifier=self.info.model_identifier,
                instanceName=self.name,
            )
        except Exception as exc:
            raise FMUError(self.name, "load library", reason=str(exc)) from exc
        remember_library(self._slave.dll._name)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = DISPATCH_LOG
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._log_id = next(LOG_IDS)
        callbacks.componentEnvironment = self._log_id
        LOG_SINKS[self._log_id] = self.messages
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks  # keep alive as long as the instance
        location = resource_location(folder, self.info.is_pythonfmu)
        path_length = len(sys.path)
        slave = self._slave
        slave.callbacks = callbacks
        slave.component = slave.fmi2Instantiate(
            self.name.encode("utf-8"), 1, self.info.guid.encode("utf-8"),  # fmi2CoSimulation
            location.encode("utf-8"), ctypes.byref(callbacks), 0, 1)
        dedupe_sys_path(path_length)
        if slave.component is None:
            LOG_SINKS.pop(self._log_id, None)
            self._unload()
            raise FMUError(self.name, "fmi2Instantiate",
                           reason=self.reason("fmi2Instantiate returned NULL"))
        self.component = self._slave.component
        dll = self._slave.dll
        self.set_real = dll.fmi2SetReal
        self.get_real = dll.fmi2GetReal
        self.do_step_raw = dll.fmi2DoStep

    def _unload(self) -> None:
        slave, self._slave = self._slave, None
        if slave is not None:
            try:
                slave.freeLibrary()
            except Exception:
                pass

    def close(self) -> None:
        """Release the instance and unload the library; idempotent, never raises.

        * normally: fmi2Terminate (once initialisation was entered), fmi2FreeInstance;
        * after fmi2Error: fmi2FreeInstance only (FMI 2.0 allows nothing else);
        * after fmi2Fatal: no call at all, as FMI 2.0 demands; the instance is abandoned
          (its memory is not reclaimed). This matters for pythonfmu 0.7.0: when Python
          code raises, its ``handle_py_exception`` already releases the slave's Python
          objects (``cleanPyObject``), and the destructor that fmi2FreeInstance runs
          releases them again; that double release corrupts the interpreter's memory and
          crashed a later garbage collection in tests here.

        In every case the library handle is released (fmpy's ``freeLibrary``), so that
        the library is unloaded once its last instance is gone. A pythonfmu library
        still loaded when the process exits runs its static destructor (the ``pyState``
        shared pointer) before its ``__attribute__((destructor))`` function, which then
        resets the destroyed pointer: a use after free that valgrind shows and that
        aborted test processes at exit ("corrupted double-linked list").
        """
        slave = self._slave
        if slave is None:
            return
        component, self.component = self.component, None
        try:
            if component is not None and self._last_bad_status == FATAL:
                ABANDONED.append(self._callbacks)
            elif component is not None:
                if self._initialised and self._last_bad_status != ERROR:
                    try:
                        slave.dll.fmi2Terminate(component)
                    except Exception:
                        pass
                slave.dll.fmi2FreeInstance(component)
        except Exception:
            pass
        finally:
            self._initialised = False
            self.set_real = self.get_real = self.do_step_raw = None
            LOG_SINKS.pop(self._log_id, None)
            self._unload()

    # -- checked calls ---------------------------------------------------------------

    def reason(self, fallback: str = "", count: int = 5) -> str:
        """The FMU's latest log messages, warnings and errors first choice.

        Parameters
        ----------
        fallback : str
            Returned when the FMU logged nothing.
        count : int
            At most this many messages: the latest of status Warning or worse, or, when
            there are none, the latest of any status.

        Returns
        -------
        str
            One message per line, latest last.
        """
        messages = [m for m in self.messages if m.status >= 1] or list(self.messages)
        text = "\n".join(str(m) for m in messages[-count:])
        return text or fallback

    def error(
        self,
        call: str,
        status: int | None,
        time: float | None = None,
        variable: str | None = None,
        fallback: str = "",
    ) -> FMUError:
        """Build the :class:`FMUError` of a failed call, quoting the FMU's log.

        Also records an Error or Fatal status, which restricts what :meth:`close` may call.
        """
        if status in (ERROR, FATAL):
            self._last_bad_status = max(self._last_bad_status, status)
        return FMUError(self.name, call, status, time, variable, self.reason(fallback))

    def check(self, call: str, status: int, time: float | None = None,
              variable: str | None = None) -> None:
        """Raise :class:`FMUError` for a status other than OK and Warning; record a
        Warning (:meth:`note_warning`) and go on."""
        if status == WARNING:
            self.note_warning(call, time, variable)
        elif status != 0:
            raise self.error(call, status, time, variable)

    def note_warning(self, call: str, time: float | None, variable: str | None = None) -> None:
        """Record an fmi2Warning (the run goes on) and log it with the FMU's message.

        Appends a :class:`StatusWarning` to :attr:`warnings` and logs it on the
        ``orchestrator.cosim`` logger at WARNING level.
        """
        warning = StatusWarning(self.name, call, time, variable, self.reason())
        self.warnings.append(warning)
        _logger.warning("%s", warning)

    def logged_errors_since(self, mark: int) -> list[LogMessage]:
        """Messages of status Error or worse logged after ``LOG_SEQ[0]`` was ``mark``."""
        return [m for m in self.messages if m.seq > mark and m.status >= ERROR]

    def terminated(self) -> bool:
        """Ask ``fmi2GetBooleanStatus(fmi2Terminated)`` (after an fmi2Discard).

        Returns
        -------
        bool
            True when the FMU says it has ended the simulation; False when it says
            otherwise or the call does not return fmi2OK.
        """
        value = ctypes.c_int(0)
        function = self.library().fmi2GetBooleanStatus
        status = function(ctypes.c_void_p(self.component), ctypes.c_int(TERMINATED_KIND),
                          ctypes.byref(value))
        return status == 0 and bool(value.value)

    def typed_ports(self, names: Sequence[str]) -> TypedPorts:
        """The non-Real variables ``names`` as one :class:`TypedPorts` (read or set)."""
        return TypedPorts(self, names)

    def library(self):
        """The loaded library (fmpy's ctypes ``CDLL``, argtypes set), for calls of the
        FMI API that this class does not wrap; raises RuntimeError when not instantiated."""
        if self._slave is None or self.component is None:
            raise RuntimeError(f"{self.name}: not instantiated")
        return self._slave.dll

    def hot_calls(self) -> HotCalls:
        """The prepared calls of a step loop: the component handle, the bound
        ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` and the preallocated arrays
        (valid until :meth:`close`)."""
        self.library()  # instantiated
        return HotCalls(self.component, self.n_in, self.in_vr, self.in_array,
                        self.in_values, self.set_real, self.do_step_raw, self.n_out,
                        self.out_vr, self.out_array, self.get_real)

    def setup_experiment(self, t_start: float, t_stop: float | None = None) -> None:
        """Call fmi2SetupExperiment (no tolerance)."""
        dll = self.library()
        status = dll.fmi2SetupExperiment(
            self.component, 0, 0.0, t_start, 0 if t_stop is None else 1, t_stop or 0.0
        )
        self.check("fmi2SetupExperiment", status, t_start)

    def set_parameters(self, values: Mapping[str, object]) -> None:
        """Set variables by name (one call each, so that an error names the variable).

        Parameters
        ----------
        values : Mapping[str, object]
            Name to value; each value is converted with :func:`coerce_value`.
        """
        dll = self.library()
        for var_name, raw in values.items():
            var = self.info.variables.get(var_name)
            if var is None:
                raise ValueError(f"{self.name}: no variable {var_name!r}")
            value = coerce_value(var, raw)
            vr = (fmi2ValueReference * 1)(var.value_reference)
            if var.type == "Real":
                call, status = "fmi2SetReal", dll.fmi2SetReal(
                    self.component, vr, 1, (ctypes.c_double * 1)(value)
                )
            elif var.type in ("Integer", "Enumeration"):
                call, status = "fmi2SetInteger", dll.fmi2SetInteger(
                    self.component, vr, 1, (ctypes.c_int * 1)(value)
                )
            elif var.type == "Boolean":
                call, status = "fmi2SetBoolean", dll.fmi2SetBoolean(
                    self.component, vr, 1, (ctypes.c_int * 1)(int(value))
                )
            else:
                call, status = "fmi2SetString", dll.fmi2SetString(
                    self.component, vr, 1, (ctypes.c_char_p * 1)(value.encode("utf-8"))
                )
            self.check(call, status, variable=var_name)

    def enter_initialization_mode(self) -> None:
        """Call fmi2EnterInitializationMode."""
        status = self.library().fmi2EnterInitializationMode(self.component)
        self._initialised = True  # from here on, terminate before freeing
        self.check("fmi2EnterInitializationMode", status)

    def exit_initialization_mode(self) -> None:
        """Call fmi2ExitInitializationMode."""
        status = self.library().fmi2ExitInitializationMode(self.component)
        self.check("fmi2ExitInitializationMode", status)

    def set_inputs(self, time: float | None = None) -> None:
        """Pass :attr:`in_values` to the FMU (one fmi2SetReal); nothing without inputs."""
        if self.n_in:
            status = self.set_real(self.component, self.in_vr, self.n_in, self.in_array)
            self.check("fmi2SetReal", status, time)

    def get_outputs(self, time: float | None = None) -> np.ndarray:
        """Read the outputs into :attr:`out_values` (one fmi2GetReal) and return it."""
        if self.n_out:
            status = self.get_real(self.component, self.out_vr, self.n_out, self.out_array)
            self.check("fmi2GetReal", status, time)
        return self.out_values

    def do_step(self, time: float, step: float) -> None:
        """Call fmi2DoStep(time, step); raise :class:`FMUError` unless it returns OK."""
        status = self.do_step_raw(self.component, time, step, 1)
        self.check("fmi2DoStep", status, time)

    def get_values(self, names: Iterable[str]) -> dict[str, float]:
        """Read Real variables by name (slow path: tests and diagnostics)."""
        names = list(names)
        vr = self._vrs(names)
        out = (fmi2Real * max(len(names), 1))()
        status = self.library().fmi2GetReal(self.component, vr, len(names), out)
        self.check("fmi2GetReal", status)
        return dict(zip(names, out[: len(names)], strict=True))

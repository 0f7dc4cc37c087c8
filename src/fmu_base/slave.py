"""Thin pythonfmu base class shared by every quadfmu FMU.

An FMU script declares its variables (``INPUTS``, ``OUTPUTS``, ``PARAMETERS``
as tuples of :class:`fmu_base.ports.Var`) and a ``make_law(params)`` that
returns a pure-Python law. The law contract (every law in
``plant_fmu`` and ``controller_fmu.laws`` keeps it):

``law = make_law(params)``
    all parameter-dependent set-up (RBF draw, differentiator start, G check,
    noise seeding); raises ``ValueError`` naming the parameter, its value and
    the rule when a parameter is bad.
``law.initial_outputs(t0) -> sequence of float``
    outputs at t0 (the experiment's start time), from parameters only, in ``OUTPUTS`` order.
``law.step(t, h, u) -> sequence of float``
    ``u`` holds the inputs at ``t`` in ``INPUTS`` order (read, never kept);
    returns the outputs after the step (docs/timing.md#step-semantics). Raises
    :class:`StepError` for a failure with a reason (non-finite state, ...).
``law.get_state() -> dict`` / ``law.set_state(dict)``
    JSON-serialisable internal state (FMU get/set state).

:class:`Law` states this contract as a :class:`typing.Protocol` (``law.INPUTS`` and
``law.OUTPUTS`` name the ports in order); every law satisfies it (a unit test checks each).

The base class does everything else: registration, parameter storage,
initialisation, input checks, logging of failures as FMI errors (never a
crash), and FMU state including the law's arrays.

A host that drives the FMU wrongly never gets an exception out of a pythonfmu
callback (pythonfmu 0.7.0 turns one into fmi2Fatal and leaves the instance half
freed, docs/tools.md#exceptions-and-statuses). Every getter, setter, mode call and
state call is guarded: an unknown value reference, a value of the wrong type, a
set of an output, of a fixed parameter after initialisation or of anything after
``fmi2Terminate``, and a call out of order are logged at Error (the call, the
value reference, the variable's name, the value), the value or the call is
ignored, a getter returns NaN (Real) or 0 (Integer) in that place, and the error
is *latched*: every later ``doStep`` returns fmi2Discard quoting it
(docs/fmu-host-contract.md). fmi2Reset is pythonfmu's: it re-creates the slave.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Integer, Real

from . import bundle
from .errors import StepError
from .ports import expand

__all__ = ["Law", "LawFactory", "QuadSlave", "StepError"]  # StepError: fmu_base.errors


@runtime_checkable
class Law(Protocol):
    """The law contract (see the module docstring) as a structural type.

    Attributes
    ----------
    INPUTS, OUTPUTS : tuple of str
        Port names, in the order of ``u`` and of the returned outputs.
    """

    INPUTS: tuple
    OUTPUTS: tuple

    def initial_outputs(self, t0: float) -> Sequence[float]:
        """Outputs at the start time ``t0``, from parameters only."""
        ...

    def step(self, t: float, h: float, u: Sequence[float]) -> Sequence[float]:
        """Advance from ``t`` to ``t + h`` with the inputs ``u`` at ``t``; the outputs after."""
        ...

    def get_state(self) -> dict:
        """JSON-serialisable internal state."""
        ...

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`."""
        ...


class LawFactory(Protocol):
    """``make_law(params)``: the law for an FMU parameter dict; ``ValueError`` if one is bad."""

    def __call__(self, params: dict) -> Law: ...


AUTHOR = "quadfmu developers"
LICENSE = "MIT"
VERSION = "0.1.0"


#: the instance's modes, in the order FMI 2.0 passes through them
INSTANTIATED, INITIALISATION, STEPPING, TERMINATED = (
    "instantiated", "initialisation mode", "stepping", "terminated")

#: resources folders that pythonfmu put on ``sys.path`` -> live slaves using each
_path_users: dict = {}

#: key of the placeholder state returned when a state cannot be taken or read
STATE_ERROR = "quadfmu_state_error"


class QuadSlave(Fmi2Slave):
    """Base class: subclasses set the declarations and ``make_law``."""

    INPUTS: tuple = ()
    OUTPUTS: tuple = ()
    PARAMETERS: tuple = ()
    DESCRIPTION: str = ""

    author = AUTHOR
    license = LICENSE
    version = VERSION

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        name = type(self).__name__
        bundle.check(self.resources, name)
        self.description = self.DESCRIPTION
        self.law = None
        self._step_law = None  # the law while stepping is allowed, else None
        self._init_error = None
        self._latched = None  # the first misuse by the host: every later doStep refuses
        self._n_errors = 0
        self._mode = INSTANTIATED
        self._time = 0.0
        # parameters: name -> scalar or list (arrays)
        self._par = {}
        for v in self.PARAMETERS:
            self._par[v.name] = list(v.start) if v.shape else v.start
        self._u = [float(v.start) for v in self.INPUTS]
        self._y = [float(v.start) for v in self.OUTPUTS]
        self._in_names = tuple(v.name for v in self.INPUTS)
        self._out_names = tuple(v.name for v in self.OUTPUTS)
        self._register_all()
        self._make_tables()
        self._track_path()

    # -- registration -----------------------------------------------------
    def _register_all(self):
        u, y, par = self._u, self._y, self._par
        for i, v in enumerate(self.INPUTS):
            self.register_variable(
                Real(
                    v.name,
                    causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous,
                    description=v.description,
                    getter=lambda i=i: u[i],
                    setter=lambda x, i=i: u.__setitem__(i, x),
                ),
                nested=False,
            )
        for i, v in enumerate(self.OUTPUTS):
            self.register_variable(
                Real(
                    v.name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    initial=Fmi2Initial.calculated,
                    description=v.description,
                    getter=lambda i=i: y[i],
                ),
                nested=False,
            )
        for fmi_name, v, k in expand(self.PARAMETERS):
            cls = Real if v.type == "Real" else Integer
            if v.shape:
                getter = lambda n=v.name, k=k: par[n][k]  # noqa: E731
                setter = lambda x, n=v.name, k=k: par[n].__setitem__(k, x)  # noqa: E731
            else:
                getter = lambda n=v.name: par[n]  # noqa: E731
                setter = lambda x, n=v.name: par.__setitem__(n, x)  # noqa: E731
            self.register_variable(
                cls(
                    fmi_name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    description=v.description,
                    getter=getter,
                    setter=setter,
                ),
                nested=False,
            )

    def _make_tables(self):
        """Getter and setter tables indexed by value reference (``None``: not allowed).

        The getters and setters below index these lists directly (no dictionary, no
        type test); a ``None`` entry, an index out of range or a negative value
        reference raises, and only then does the slow path find out what was wrong.
        """
        n = len(self.vars)
        self._info = [None] * n  # vr -> (name, "Real"/"Integer", causality)
        get_r, get_i = [None] * n, [None] * n
        set_r, set_i = [None] * n, [None] * n  # before the end of initialisation
        run_r, run_i = [None] * n, [None] * n  # while stepping: inputs only
        for vr, var in self.vars.items():
            kind = "Real" if isinstance(var, Real) else "Integer"
            causality = var.causality.name
            self._info[vr] = (var.name, kind, causality)
            (get_r if kind == "Real" else get_i)[vr] = var.getter
            if causality in ("input", "parameter"):
                (set_r if kind == "Real" else set_i)[vr] = var.setter
            if causality == "input":
                (run_r if kind == "Real" else run_i)[vr] = var.setter
        self._get_r, self._get_i = get_r, get_i
        self._tables = {INSTANTIATED: (set_r, set_i), INITIALISATION: (set_r, set_i),
                        STEPPING: (run_r, run_i), TERMINATED: ([], [])}
        self._set_r, self._set_i = set_r, set_i
        self._in_vrs = [vr for vr, i in enumerate(self._info) if i[2] == "input"]
        self._out_vrs = [vr for vr, i in enumerate(self._info) if i[2] == "output"]
        self._fast_in = self._in_vrs  # None once inputs may no longer be set

    def _track_path(self):
        # pythonfmu inserts the resources folder at the head of sys.path at every
        # fmi2Instantiate and never removes it; the last slave of that folder to be
        # freed removes it (__del__), so instantiate/free cycles do not grow sys.path.
        # The bundled modules are imported by then.
        res = self.resources
        self._path_entry = None
        if res and res in sys.path:
            _path_users[res] = _path_users.get(res, 0) + 1
            self._path_entry = res

    def __del__(self):
        res = getattr(self, "_path_entry", None)
        if res is None:
            return
        try:
            left = _path_users.get(res, 1) - 1
            if left > 0:
                _path_users[res] = left
            else:
                _path_users.pop(res, None)
                sys.path[:] = [p for p in sys.path if p != res]
        except Exception:  # never raise from a destructor
            pass

    def _set_mode(self, mode):
        self._mode = mode
        self._set_r, self._set_i = self._tables[mode]
        self._fast_in = None if mode == TERMINATED else self._in_vrs

    # -- to be provided by the FMU script --------------------------------
    def make_law(self, params: dict) -> Law:  # pragma: no cover - abstract
        """The law for the parameter values (:class:`LawFactory`); set by each FMU script."""
        raise NotImplementedError

    def params(self) -> dict:
        """Parameter values as the law receives them (arrays as tuples)."""
        return {k: (tuple(v) if isinstance(v, list) else v) for k, v in self._par.items()}

    # -- errors -----------------------------------------------------------
    def _fail(self, msg: str):
        self.log(f"{type(self).__name__} ({self.instance_name}): {msg}", Fmi2Status.error)

    def _misuse(self, msg: str):
        """Log the host's misuse at Error and latch it: the next doStep refuses."""
        try:
            self._fail(msg)
            self._n_errors += 1
            if self._latched is None:
                self._latched = msg
            self._step_law = None
        except Exception:  # pragma: no cover - logging itself failed; stay silent
            pass

    def _describe(self, vr) -> str:
        info = self._info[vr] if isinstance(vr, int) and 0 <= vr < len(self._info) else None
        if info is None:
            if isinstance(vr, int) and vr < 0:  # pythonfmu passes an fmi2ValueReference as a C int
                vr &= 0xFFFFFFFF
            return f"value reference {vr} is not a variable of this FMU"
        name, kind, causality = info
        return f"value reference {vr} ({name}, {kind} {causality})"

    def _why_not_set(self, vr, kind) -> str | None:
        """Why a set of ``vr`` with a value of ``kind`` is refused now (None: allowed)."""
        info = self._info[vr] if isinstance(vr, int) and 0 <= vr < len(self._info) else None
        if info is None:
            return self._describe(vr)
        name, vkind, causality = info
        what = self._describe(vr)
        if vkind != kind:
            return f"{what} is not a{'n' if kind == 'Integer' else ''} {kind}"
        if causality == "output":
            return f"{what} is an output and cannot be set"
        if self._mode == TERMINATED:
            return f"{what} cannot be set after fmi2Terminate"
        if causality == "parameter" and self._mode == STEPPING:
            return (f"{what} is a fixed parameter and cannot be set after "
                    "fmi2ExitInitializationMode")
        return None

    def _set_slow(self, call, kind, vrs, values):
        for vr, x in zip(vrs, values, strict=False):
            why = self._why_not_set(vr, kind)
            if why is None:
                try:
                    self.vars[vr].setter(x)
                    continue
                except Exception as e:
                    why = f"{self._describe(vr)}: {type(e).__name__}: {e}"
            self._misuse(f"{call}: {why}; the value {x!r} is ignored")
        if len(vrs) != len(values):
            self._misuse(f"{call}: {len(vrs)} value references but {len(values)} values")

    def _get_slow(self, call, kind, vrs, default):
        out = []
        for vr in vrs:
            info = self._info[vr] if isinstance(vr, int) and 0 <= vr < len(self._info) else None
            if info is None or info[1] != kind:
                why = (self._describe(vr) if info is None
                       else f"{self._describe(vr)} is not a{'n' if kind == 'Integer' else ''} "
                            f"{kind}")
            else:
                try:
                    out.append((float if kind == "Real" else int)(self.vars[vr].getter()))
                    continue
                except Exception as e:
                    why = f"{self._describe(vr)}: {type(e).__name__}: {e}"
            self._misuse(f"{call}: {why}; {default!r} is returned in its place")
            out.append(default)
        return out

    def _out_of_order(self, call, allowed):
        self._misuse(f"{call} is not allowed in {self._mode} (only in {allowed}); "
                     "the call is ignored")

    # -- getters and setters (hot: called every step) -------------------------
    def set_real(self, vrs, values):
        """fmi2SetReal: set the inputs (and, before initialisation ends, parameters)."""
        if vrs == self._fast_in:  # the host sets every input, in declaration order
            self._u[:] = values
            return
        try:
            if min(vrs, default=0) < 0:
                raise IndexError
            table = self._set_r
            for vr, x in zip(vrs, values, strict=True):
                table[vr](x)
        except Exception:
            self._set_slow("fmi2SetReal", "Real", vrs, values)

    def set_integer(self, vrs, values):
        """fmi2SetInteger: set Integer parameters before initialisation ends."""
        try:
            if min(vrs, default=0) < 0:
                raise IndexError
            table = self._set_i
            for vr, x in zip(vrs, values, strict=True):
                table[vr](x)
        except Exception:
            self._set_slow("fmi2SetInteger", "Integer", vrs, values)

    def set_boolean(self, vrs, values):
        """fmi2SetBoolean: these FMUs have no Boolean variable; every reference is refused."""
        self._set_slow("fmi2SetBoolean", "Boolean", vrs, values)

    def set_string(self, vrs, values):
        """fmi2SetString: these FMUs have no String variable; every reference is refused."""
        self._set_slow("fmi2SetString", "String", vrs, values)

    def get_real(self, vrs):
        """fmi2GetReal: one float per reference, NaN for a reference that is not a Real."""
        try:
            if vrs == self._out_vrs:  # the host reads every output, in declaration order
                return list(map(float, self._y))
            if min(vrs, default=0) < 0:
                raise IndexError
            get = self._get_r
            return [float(get[vr]()) for vr in vrs]
        except Exception:
            return self._get_slow("fmi2GetReal", "Real", vrs, math.nan)

    def get_integer(self, vrs):
        """fmi2GetInteger: one int per reference, 0 for a reference that is not an Integer."""
        try:
            if min(vrs, default=0) < 0:
                raise IndexError
            get = self._get_i
            return [int(get[vr]()) for vr in vrs]
        except Exception:
            return self._get_slow("fmi2GetInteger", "Integer", vrs, 0)

    def get_boolean(self, vrs):
        """fmi2GetBoolean: no Boolean variable; False for every reference."""
        return self._get_slow("fmi2GetBoolean", "Boolean", vrs, False)

    def get_string(self, vrs):
        """fmi2GetString: no String variable; an empty string for every reference."""
        return self._get_slow("fmi2GetString", "String", vrs, "")

    # -- FMI modes --------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        """fmi2SetupExperiment: only before fmi2EnterInitializationMode."""
        if self._mode != INSTANTIATED:
            self._out_of_order("fmi2SetupExperiment", INSTANTIATED)
            return
        try:
            self._time = float(start_time)
        except Exception as e:  # pragma: no cover - the C side always passes a double
            self._misuse(f"fmi2SetupExperiment: start time {start_time!r}: {e}")

    def enter_initialization_mode(self):
        """fmi2EnterInitializationMode: only after instantiation (or setup)."""
        if self._mode != INSTANTIATED:
            self._out_of_order("fmi2EnterInitializationMode", INSTANTIATED)
            return
        self._set_mode(INITIALISATION)

    def exit_initialization_mode(self):
        """fmi2ExitInitializationMode: make the law from the parameters; never raises.

        pythonfmu ignores the return value here and turns an exception into
        fmi2Fatal, after which freeing the instance crashes the host. So a failure
        (a bad parameter) is logged now and reported as fmi2Discard by the first doStep.
        """
        if self._mode != INITIALISATION:
            self._out_of_order("fmi2ExitInitializationMode", INITIALISATION)
            return
        self._init_error = None
        try:
            self.law = self.make_law(self.params())
            self._y[:] = self.law.initial_outputs(self._time)
        except Exception as e:
            self.law = None
            self._init_error = f"initialisation failed: {type(e).__name__}: {e}"
            self._fail(self._init_error)
        self._set_mode(STEPPING)
        self._step_law = self.law if self._latched is None else None

    def terminate(self):
        """fmi2Terminate: only while stepping (after initialisation)."""
        if self._mode != STEPPING:
            self._out_of_order("fmi2Terminate", STEPPING)
            return
        self._set_mode(TERMINATED)
        self._step_law = None

    def _refuse_step(self, current_time) -> bool:
        if self._latched is not None:
            more = f" (and {self._n_errors - 1} more)" if self._n_errors > 1 else ""
            why = f"refused after an earlier error{more}: {self._latched}"
        elif self._mode == STEPPING and self._init_error:
            self._fail(self._init_error)  # the very message of exitInitializationMode
            return False
        elif self._mode == STEPPING:
            why = "no law: the FMU state is not initialised"
        elif self._mode == TERMINATED:
            why = "fmi2DoStep is not allowed after fmi2Terminate"
        else:
            why = f"fmi2DoStep is not allowed in {self._mode} (before initialisation)"
        self._fail(f"t={current_time:.6g}: {why}")
        return False

    def do_step(self, current_time, step_size):
        law = self._step_law
        if law is None:
            return self._refuse_step(current_time)
        u = self._u
        s = sum(u)
        if s - s != 0.0:  # NaN or inf somewhere, or finite inputs whose sum overflowed
            bad = [n for n, x in zip(self._in_names, u, strict=True) if not math.isfinite(x)]
            if bad:
                self._fail(f"t={current_time:.6g}: input {', '.join(bad)} is not finite ({u})")
                return False
        try:
            y = law.step(current_time, step_size, u)
        except StepError as e:
            self._fail(f"t={current_time:.6g}: {e}")
            return False
        except Exception as e:
            self._fail(f"t={current_time:.6g}: {type(e).__name__}: {e}")
            return False
        s = sum(y)
        if s - s != 0.0:  # an output NaN or inf (or finite outputs whose sum overflowed)
            bad = [n for n, x in zip(self._out_names, y, strict=True) if not math.isfinite(x)]
            if bad:  # never returned as OK: the outputs keep their values before the step
                self._fail(f"t={current_time:.6g}: output {', '.join(bad)} is not finite "
                           "after the step (the law's state diverged; a parameter too large?)")
                return False
        self._y[:] = y
        return True

    # -- FMU state --------------------------------------------------------
    def _get_fmu_state(self):
        try:
            return copy.deepcopy(
                {
                    "par": self._par,
                    "u": self._u,
                    "y": self._y,
                    "law": self.law.get_state() if self.law is not None else None,
                }
            )
        except Exception as e:  # an exception here would be fmi2Fatal
            why = f"fmi2GetFMUstate failed: {type(e).__name__}: {e}"
            self._misuse(why)
            return {STATE_ERROR: why}

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, dict) or STATE_ERROR in state:
                raise ValueError(
                    state.get(STATE_ERROR) if isinstance(state, dict)
                    else f"not a state of this FMU: {type(state).__name__}")
            self._restore(copy.deepcopy(state))
        except Exception as e:  # an exception here would be fmi2Fatal
            self.law = None
            self._init_error = f"setFMUstate failed: {type(e).__name__}: {e}"
            self._misuse(self._init_error)
        else:
            ok = self._mode == STEPPING and self._latched is None
            self._step_law = self.law if ok else None

    def _restore(self, state):
        par = state["par"]
        if set(par) != set(self._par):
            raise ValueError("the state's parameters are not this FMU's")
        self._par.update(par)
        self._u[:] = state["u"]
        self._y[:] = state["y"]
        if state["law"] is None:
            self.law = None
        else:
            self.law = self.make_law(self.params())
            self.law.set_state(state["law"])

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        try:
            return json.dumps(state).encode("utf-8")
        except Exception as e:  # an exception here would be fmi2Fatal
            why = f"fmi2SerializeFMUstate failed: {type(e).__name__}: {e}"
            return json.dumps({STATE_ERROR: why}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        try:
            return json.loads(state.decode("utf-8"))
        except Exception as e:  # an exception here would be fmi2Fatal
            return {STATE_ERROR: f"fmi2DeSerializeFMUstate failed: {type(e).__name__}: {e}"}

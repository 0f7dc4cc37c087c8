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
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Integer, Real

from . import bundle
from .ports import expand


class StepError(Exception):
    """A law's step failed for a reason the FMU reports as an FMI error."""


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
        self._init_error = None
        self._time = 0.0
        # parameters: name -> scalar or list (arrays)
        self._par = {}
        for v in self.PARAMETERS:
            self._par[v.name] = list(v.start) if v.shape else v.start
        self._u = [float(v.start) for v in self.INPUTS]
        self._y = [float(v.start) for v in self.OUTPUTS]
        self._in_names = tuple(v.name for v in self.INPUTS)
        self._register_all()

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

    # -- to be provided by the FMU script --------------------------------
    def make_law(self, params: dict) -> Law:  # pragma: no cover - abstract
        """The law for the parameter values (:class:`LawFactory`); set by each FMU script."""
        raise NotImplementedError

    def params(self) -> dict:
        """Parameter values as the law receives them (arrays as tuples)."""
        return {k: (tuple(v) if isinstance(v, list) else v) for k, v in self._par.items()}

    # -- FMI --------------------------------------------------------------
    def _fail(self, msg: str):
        self.log(f"{type(self).__name__} ({self.instance_name}): {msg}", Fmi2Status.error)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = start_time

    def exit_initialization_mode(self):
        # pythonfmu ignores the return value here and turns an exception into
        # fmi2Fatal, after which freeing the instance crashes the host. So a
        # failure is logged now and reported as fmi2Discard by the first doStep.
        self._init_error = None
        try:
            self.law = self.make_law(self.params())
            self._y[:] = self.law.initial_outputs(self._time)
        except Exception as e:
            self.law = None
            self._init_error = f"initialisation failed: {type(e).__name__}: {e}"
            self._fail(self._init_error)

    def do_step(self, current_time, step_size):
        if self.law is None:
            self._fail(self._init_error or "doStep before initialisation")
            return False
        u = self._u
        s = sum(u)
        if s - s != 0.0:  # NaN or inf somewhere (one pass in C)
            bad = [n for n, x in zip(self._in_names, u, strict=True) if not math.isfinite(x)]
            self._fail(f"t={current_time:.6g}: input {', '.join(bad)} is not finite ({u})")
            return False
        try:
            self._y[:] = self.law.step(current_time, step_size, u)
        except StepError as e:
            self._fail(f"t={current_time:.6g}: {e}")
            return False
        except Exception as e:
            self._fail(f"t={current_time:.6g}: {type(e).__name__}: {e}")
            return False
        return True

    def _get_fmu_state(self):
        return copy.deepcopy(
            {
                "par": self._par,
                "u": self._u,
                "y": self._y,
                "law": self.law.get_state() if self.law is not None else None,
            }
        )

    def _set_fmu_state(self, state):
        try:
            self._restore(copy.deepcopy(state))
        except Exception as e:  # an exception here would be fmi2Fatal
            self.law = None
            self._init_error = f"setFMUstate failed: {type(e).__name__}: {e}"
            self._fail(self._init_error)

    def _restore(self, state):
        self._par.clear()
        self._par.update(state["par"])
        self._u[:] = state["u"]
        self._y[:] = state["y"]
        if state["law"] is None:
            self.law = None
        else:
            self.law = self.make_law(self.params())
            self.law.set_state(state["law"])

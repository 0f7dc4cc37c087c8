"""Test FMU that fails on purpose, in the ways the master must handle.

A pass-through: after doStep(t_k) ``y`` is the input ``u`` it was given, ``n_steps``
counts the doSteps. From the step whose communication point reaches ``fail_at``
(``fail_at < 0``: never), ``mode`` picks the failure:

* 0: doStep logs an error and returns False (fmi2Discard);
* 1: doStep raises (pythonfmu 0.7.0 returns fmi2Fatal);
* 2: doStep succeeds but ``y`` becomes NaN (the FMU reports nothing);
* 3: reading ``y`` raises (fmi2Fatal from fmi2GetReal after that doStep);
* 4: exit_initialization_mode raises (fmi2Fatal from fmi2ExitInitializationMode;
  ``fail_at`` is not used).

Whatever the mode, a non-finite input ``u`` fails the step as quadfmu's FMUs do: an
error naming the input is logged and doStep returns False (fmi2Discard). Setting the
parameter ``limit`` to a negative value raises in its setter (fmi2Fatal from
fmi2SetReal). Every failure's reason starts with ``fault (<instance name>):``.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class QfTestFault(Fmi2Slave):
    """Pass-through that fails on purpose."""

    description = "quadfmu master test: failing pass-through"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at = -1.0
        self.mode = 0
        self.limit = 1.0
        self.u = 0.0
        self.y = 0.0
        self.n_steps = 0.0
        self._broken = False
        self.register_variable(
            Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("limit", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                 getter=lambda: self.limit, setter=self._set_limit)
        )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                 getter=self._get_y)
        )
        self.register_variable(
            Real("n_steps", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
        )

    def _reason(self, text):
        return f"fault ({self.instance_name}): {text}"

    def _set_limit(self, value):
        if value < 0:
            raise ValueError(self._reason(f"limit={value!r} must be >= 0"))
        self.limit = value

    def _get_y(self):
        if self._broken:
            raise RuntimeError(self._reason("y cannot be read after the failing step"))
        return self.y

    def exit_initialization_mode(self):
        if self.mode == 4:
            raise RuntimeError(self._reason("exit_initialization_mode raises"))
        self.y = 0.0

    def do_step(self, current_time, step_size):
        if not math.isfinite(self.u):
            self.log(self._reason(f"t={current_time!r}: input u is not finite ({self.u!r})"),
                     Fmi2Status.error)
            return False
        failing = self.fail_at >= 0.0 and current_time >= self.fail_at - 1e-12
        if failing and self.mode == 0:
            self.log(self._reason(f"refuses to step at t={current_time!r}"), Fmi2Status.error)
            return False
        if failing and self.mode == 1:
            raise RuntimeError(self._reason(f"do_step raises at t={current_time!r}"))
        self.y = math.nan if failing and self.mode == 2 else self.u
        self._broken = failing and self.mode == 3
        self.n_steps += 1.0
        return True

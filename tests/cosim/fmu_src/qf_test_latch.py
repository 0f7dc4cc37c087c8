"""Test "plant" for the master's tests: a latch and an integrator.

Over doStep(t_k, h) it applies the inputs it was given; after the step ``xa``/``xb`` (the
state at t_{k+1}) equal the inputs ``a``/``b`` it was given, and ``acc`` integrates
``a`` (``acc += a * h``). ``a_act`` (an interval output) is the ``a`` applied over
[t_k, t_{k+1}). Initial state: ``x0`` for ``xa`` and ``xb``, 0 for ``acc``. ``n_set_a``
counts how often the master has set ``a`` (read after a step, it includes that step's
set).
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class QfTestLatch(Fmi2Slave):
    """Latch plant (state at t_{k+1} after the step)."""

    description = "quadfmu master test: latch plant"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 0.0
        self.a = 0.0
        self.b = 0.0
        self.xa = 0.0
        self.xb = 0.0
        self.acc = 0.0
        self.a_act = 0.0
        self.n_set_a = 0.0
        self.register_variable(
            Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("a", causality=Fmi2Causality.input, getter=lambda: self.a, setter=self._set_a)
        )
        self.register_variable(Real("b", causality=Fmi2Causality.input))
        for name in ("xa", "xb", "acc", "a_act", "n_set_a"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
            )

    def _set_a(self, value):
        self.a = value
        self.n_set_a += 1.0

    def exit_initialization_mode(self):
        self.xa = float(self.x0)
        self.xb = float(self.x0)
        self.a_act = 0.0

    def do_step(self, current_time, step_size):
        self.a_act = self.a
        self.acc += self.a * step_size
        self.xa = self.a
        self.xb = self.b
        return True

"""Test "controller" for the master's tests.

After doStep(t_k) its outputs are commands computed from the inputs it was given (values
at t_k) and held on [t_k, t_{k+1}) (docs/timing.md, Interval and instant outputs): ``y = k * u`` and
``z = v``. After initialisation both equal the parameter ``y0`` (the t0 command).
``n_steps`` (not an interval output) counts doSteps: the value at t_{k+1}.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class QfTestGain(Fmi2Slave):
    """Gain controller with interval outputs."""

    description = "quadfmu master test: gain controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.y0 = 0.0
        self.u = 0.0
        self.v = 0.0
        self.y = 0.0
        self.z = 0.0
        self.n_steps = 0.0
        for name in ("k", "y0"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        for name in ("u", "v"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("y", "z", "n_steps"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
            )

    def exit_initialization_mode(self):
        self.y = float(self.y0)
        self.z = float(self.y0)

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u
        self.z = self.v
        self.n_steps += 1.0
        return True

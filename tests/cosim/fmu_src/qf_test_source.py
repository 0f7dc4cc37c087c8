"""Test source for the master's tests: a counter on the communication grid.

``y`` starts at ``y0`` and grows by ``rate`` per doStep, so after doStep(t_k) it is
``y0 + (k + 1) * rate``: the value at t_{k+1} (docs/timing.md, Step semantics: a
trajectory's outputs after the step are values at t_{k+1}). ``t_last`` and ``dt_last``
echo the arguments of the
last doStep, ``n_steps`` counts them (``count`` too, as an Integer output, which the master may not
connect to a Real input). With ``fail_at >= 0`` the step whose
communication point reaches ``fail_at`` fails: ``fail_mode`` 0 returns False
(fmi2Discard) after logging a reason, 1 raises (fmi2Fatal).
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class QfTestSource(Fmi2Slave):
    """Counter source (value at t_{k+1} after the step)."""

    description = "quadfmu master test: counter source"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y0 = 0.0
        self.rate = 1
        self.fail_at = -1.0
        self.fail_mode = 0
        self.y = 0.0
        self.t_last = -1.0
        self.dt_last = -1.0
        self.n_steps = 0.0
        self.count = 0
        self.register_variable(
            Real("y0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Integer("rate", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Integer(
                "fail_mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed
            )
        )
        for name in ("y", "t_last", "dt_last", "n_steps"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
            )
        self.register_variable(
            Integer("count", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
        )

    def exit_initialization_mode(self):
        self.y = float(self.y0)

    def do_step(self, current_time, step_size):
        if self.fail_at >= 0.0 and current_time >= self.fail_at - 1e-12:
            reason = f"source refuses to step at t={current_time!r}"
            if self.fail_mode == 1:
                raise RuntimeError(reason)
            self.log(reason, Fmi2Status.error)
            return False
        self.y += self.rate
        self.t_last = current_time
        self.dt_last = step_size
        self.n_steps += 1.0
        self.count += 1
        return True

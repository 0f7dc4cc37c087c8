"""Test FMU that ends the simulation itself (issue 11): ``y`` counts doSteps; the step
from the first communication point at or after ``stop_at`` returns False (fmi2Discard;
pythonfmu 0.7.0 then reports fmi2Terminated true) without logging an error: the FMU has
reached its end, it has not failed.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class QfT11Stop(Fmi2Slave):
    """A counter that stops the simulation at ``stop_at``."""

    description = "quadfmu issue 11 test: ends the simulation at stop_at"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stop_at = 1e300
        self.y = 0.0
        self.register_variable(
            Real("stop_at", causality=Fmi2Causality.parameter,
                 variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
        )

    def do_step(self, current_time, step_size):
        if current_time >= self.stop_at - 1e-12:
            self.log(f"end of the experiment at t={current_time!r}", Fmi2Status.ok)
            return False
        self.y += 1.0
        return True

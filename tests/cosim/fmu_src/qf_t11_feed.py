"""Test FMU with direct feedthrough (issue 11): ``y = g * u + c``, computed by its getter
from the input it was last given (so ``y`` can be read right after ``u`` is set, with no
step), and ``w``, the number of doSteps so far (no feedthrough).

The build helper (``qf_t11_build``) declares ``y`` dependent on ``u`` and ``w`` on no
input; its ``QfT11FeedNoDeps`` copy keeps pythonfmu's ModelStructure (no
``dependencies`` attribute: every output depends on every input, FMI 2.0's default).
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class QfT11Feed(Fmi2Slave):
    """A gain whose output feeds through."""

    description = "quadfmu issue 11 test: direct feedthrough y = g*u + c"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.g = 1.0
        self.c = 0.0
        self.u = 0.0
        self.w = 0.0
        for name in ("g", "c"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                 getter=lambda: self.g * self.u + self.c)
        )
        self.register_variable(
            Real("w", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated)
        )

    def do_step(self, current_time, step_size):
        self.w += 1.0
        return True

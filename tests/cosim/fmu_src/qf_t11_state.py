"""Test FMU with an initial state (issue 11): ``x[1]`` (``initial="exact"``, start 1)
integrates the input ``u`` (start 0: an unconnected input keeps its start value, which a
host may set): ``x[1] += u * h`` per doStep; ``der(x)`` = ``u`` (a direct-feedthrough
output, ``initial="calculated"``: it cannot be given a start value). ``k_local`` is a
local with ``initial="exact"`` (a start value may be given) that scales the integration.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Initial


class QfT11State(Fmi2Slave):
    """An integrator whose initial state is a start value."""

    description = "quadfmu issue 11 test: initial state with initial=exact"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x1 = 1.0
        self.u = 0.0
        self.k_local = 1.0
        self.register_variable(
            Real("x[1]", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                 getter=lambda: self.x1, setter=self._set_x1), nested=False
        )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real("der(x)", causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                 getter=lambda: self.k_local * self.u), nested=False
        )
        self.register_variable(
            Real("k_local", causality=Fmi2Causality.local, initial=Fmi2Initial.exact)
        )

    def _set_x1(self, value):
        self.x1 = value

    def do_step(self, current_time, step_size):
        self.x1 += self.k_local * self.u * step_size
        return True

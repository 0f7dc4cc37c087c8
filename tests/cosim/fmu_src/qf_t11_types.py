"""Test FMU with a port of every FMI type (issue 11): Real, Integer, Boolean, String and
an Integer that the build helper turns into an Enumeration (``qf_t11_build``).

Parameters ``p_real p_int p_bool p_str p_enum``, inputs ``u_*`` and outputs ``y_*`` of the
same five types. After initialisation ``y_* = p_*``. After doStep number n (n = 1, 2 ...):

* ``y_real = u_real + p_real``
* ``y_int = u_int + p_int + n``
* ``y_bool = u_bool != p_bool``
* ``y_str = f"{p_str}{n}:{u_str}"``
* ``y_enum = 1 + (u_enum + n) % 3`` (items 1, 2, 3)

computed from the inputs it was given: no output depends directly on an input.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial

_DISCRETE = Fmi2Variability.discrete


class QfT11Types(Fmi2Slave):
    """Every FMI type in, out and as a parameter."""

    description = "quadfmu issue 11 test: every variable type"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.p_real, self.p_int, self.p_bool, self.p_str, self.p_enum = 0.5, 10, False, "s", 1
        self.u_real, self.u_int, self.u_bool, self.u_str, self.u_enum = 0.0, 0, False, "", 1
        self.y_real, self.y_int, self.y_bool, self.y_str, self.y_enum = 0.0, 0, False, "", 1
        self.n = 0
        fixed = Fmi2Variability.fixed
        param = Fmi2Causality.parameter
        self.register_variable(Real("p_real", causality=param, variability=fixed))
        self.register_variable(Integer("p_int", causality=param, variability=fixed))
        self.register_variable(Boolean("p_bool", causality=param, variability=fixed))
        self.register_variable(String("p_str", causality=param, variability=fixed))
        self.register_variable(Integer("p_enum", causality=param, variability=fixed))
        self.register_variable(Real("u_real", causality=Fmi2Causality.input))
        for cls, name in ((Integer, "u_int"), (Boolean, "u_bool"), (String, "u_str"),
                          (Integer, "u_enum")):
            self.register_variable(cls(name, causality=Fmi2Causality.input,
                                       variability=_DISCRETE))
        calc = Fmi2Initial.calculated
        self.register_variable(Real("y_real", causality=Fmi2Causality.output, initial=calc))
        for cls, name in ((Integer, "y_int"), (Boolean, "y_bool"), (String, "y_str"),
                          (Integer, "y_enum")):
            self.register_variable(cls(name, causality=Fmi2Causality.output,
                                       variability=_DISCRETE, initial=calc))

    def exit_initialization_mode(self):
        self.y_real, self.y_int = float(self.p_real), int(self.p_int)
        self.y_bool = bool(self.p_bool)
        self.y_str, self.y_enum = str(self.p_str), int(self.p_enum)

    def do_step(self, current_time, step_size):
        self.n += 1
        self.y_real = self.u_real + self.p_real
        self.y_int = int(self.u_int) + int(self.p_int) + self.n
        self.y_bool = bool(self.u_bool) != bool(self.p_bool)
        self.y_str = f"{self.p_str}{self.n}:{self.u_str}"
        self.y_enum = 1 + (int(self.u_enum) + self.n) % 3
        return True

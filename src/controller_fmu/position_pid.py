"""PositionPID FMU: the position PID baseline with anti-windup.

Law: docs/controllers.md#position-pid; ports: docs/ports.md#roles-and-ports.
"""

from controller_fmu.laws import pid
from controller_fmu.laws.common import axis_param_vars
from controller_fmu.position_slave import NOMINAL_PARAMETERS, PositionSlave

Params = pid.PositionPIDParams


class PositionPID(PositionSlave):
    """Position PID: a = ẍd + kp·e + kd·ė + ki·∫e, clamped and conditional integrator."""

    DESCRIPTION = (
        "Position PID baseline with anti-windup (integrator clamp and conditional "
        "integration) on the nominal model: thrust and desired roll/pitch from the "
        "reference and world position/velocity"
    )
    PARAMETERS = (
        *axis_param_vars(Params, "kp", "1/s2", "proportional gain on the {axis} position error"),
        *axis_param_vars(Params, "kd", "1/s", "derivative gain on the {axis} velocity error"),
        *axis_param_vars(Params, "ki", "1/s3", "integral gain on the {axis} position error"),
        *axis_param_vars(Params, "i_max", "m/s2",
                         "clamp of the {axis} integral term ki*integral(e) (anti-windup)"),
        *NOMINAL_PARAMETERS,
    )  # fmt: skip

    def make_law(self, params):
        return pid.make_position_law(params)

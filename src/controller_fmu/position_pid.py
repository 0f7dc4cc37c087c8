"""PositionPID FMU: the position PID baseline with anti-windup (SPEC §6, §9)."""

from controller_fmu.laws import pid
from controller_fmu.laws.common import (
    POSITION_INPUTS,
    POSITION_OUTPUTS,
    axis_param_vars,
    param_var,
    port_vars,
)
from fmu_base.slave import QuadSlave

P = pid.PositionPIDParams


class PositionPID(QuadSlave):
    """Position PID: a = ẍd + kp·e + kd·ė + ki·∫e, clamped and conditional integrator."""

    DESCRIPTION = (
        "Position PID baseline with anti-windup (integrator clamp and conditional "
        "integration) on the nominal model: thrust and desired roll/pitch from the "
        "reference and world position/velocity"
    )
    INPUTS = port_vars(POSITION_INPUTS)
    OUTPUTS = port_vars(POSITION_OUTPUTS, interval=True)
    PARAMETERS = (
        *axis_param_vars(P, "kp", "1/s2", "proportional gain on the {axis} position error"),
        *axis_param_vars(P, "kd", "1/s", "derivative gain on the {axis} velocity error"),
        *axis_param_vars(P, "ki", "1/s3", "integral gain on the {axis} position error"),
        *axis_param_vars(
            P, "i_max", "m/s2", "clamp of the {axis} integral term ki*integral(e) (anti-windup)"
        ),
        param_var(P, "m_nom", "kg", "nominal vehicle mass known to the controller"),
        param_var(P, "g", "m/s2", "gravitational acceleration fed forward"),
        param_var(P, "tilt_max", "rad", "limit of the desired roll and pitch angles"),
    )

    def make_law(self, params):
        return pid.make_position_law(params)

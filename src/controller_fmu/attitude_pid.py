"""AttitudePID FMU: the paper's cascade attitude PID (paper §4).

Law: docs/controllers.md#attitude-pid; ports: docs/ports.md#roles-and-ports.
"""

from controller_fmu.laws import pid
from controller_fmu.laws.common import (
    ATTITUDE_INPUTS,
    ATTITUDE_OUTPUTS,
    AXES_ATT,
    AXES_RATE,
    axis_param_vars,
    port_vars,
)
from fmu_base.ports import parameter_vars
from fmu_base.slave import QuadSlave

Params = pid.AttitudePIDParams


class AttitudePID(QuadSlave):
    """Cascade PID: ω_d = kp3·(x3d − x3); M = kp4·e4 + kd4·ė4 + ki4·∫e4, e4 = ω_d − x4."""

    DESCRIPTION = (
        "Cascade attitude PID of An, Zhou & Wang (2024): angle P loop to body-rate "
        "set-points, rate PID to torques"
    )
    INPUTS = port_vars(ATTITUDE_INPUTS)
    OUTPUTS = port_vars(ATTITUDE_OUTPUTS, interval=True)
    PARAMETERS = (
        *axis_param_vars(Params, "kp3", "1/s", "angle-loop gain kp3 ({axis})", AXES_ATT),
        *axis_param_vars(Params, "kp4", "N.m.s/rad", "rate-loop proportional gain kp4 ({axis})",
                         AXES_RATE),
        *axis_param_vars(Params, "kd4", "N.m.s2/rad", "rate-loop derivative gain kd4 ({axis})",
                         AXES_RATE),
        *axis_param_vars(Params, "ki4", "N.m/rad", "rate-loop integral gain ki4 ({axis})",
                         AXES_RATE),
        *parameter_vars(Params, (
            ("deriv_N", "rad/s", "derivative filter coefficient N (0: raw backward difference)"),
            ("rate_ff", "1", "1: add the body rates of [0, 0, dpsid] to the rate set-point"),
        )),
    )  # fmt: skip

    def make_law(self, params):
        return pid.make_attitude_law(params)

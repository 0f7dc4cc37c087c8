"""AttitudeMFISMC FMU: the paper's model-free iterative sliding-mode attitude control.

Law: docs/controllers.md#mfismc-attitude-controller; ports: docs/ports.md#roles-and-ports.
"""

from controller_fmu.laws import mfismc
from controller_fmu.laws.common import (
    ATTITUDE_INPUTS,
    ATTITUDE_OUTPUTS,
    AXES_ATT,
    axis_param_vars,
    port_vars,
)
from fmu_base.ports import parameter_var, parameter_vars, real_var
from fmu_base.slave import QuadSlave

Params = mfismc.MFISMCParams


class AttitudeMFISMC(QuadSlave):
    """MFISMC, eq. (33): M = G⁻¹(ẍ3d − F1·x_l + τH1ė3 + k1·tanh(k2·s2) + k3·sign(s2))."""

    DESCRIPTION = (
        "Model-free iterative sliding-mode attitude controller of An, Zhou & Wang (2024), "
        "eq. (33), with a linear tracking differentiator on phid and thetad: body torques"
    )
    INPUTS = port_vars(ATTITUDE_INPUTS)
    OUTPUTS = (
        *port_vars(ATTITUDE_OUTPUTS, interval=True),
        real_var("phid_f", "rad", "roll set-point after the tracking differentiator",
                 interval=True),
        real_var("thetad_f", "rad", "pitch set-point after the tracking differentiator",
                 interval=True),
        real_var("dphid_f", "rad/s", "rate of phid_f from the tracking differentiator",
                 interval=True),
        real_var("dthetad_f", "rad/s", "rate of thetad_f from the tracking differentiator",
                 interval=True),
    )  # fmt: skip
    PARAMETERS = (
        parameter_var(Params, "F1", "1/s2", "approximate model dx4 = F1*x_l + G*M, "
                      "x_l = [phi theta psi p q r], 3x6 row major; columns 4-6 in 1/s", (3, 6)),
        parameter_var(Params, "G", "1/(kg.m2)", "input matrix G of dx4 = F1*x_l + G*M, 3x3 row "
                      "major (rank 3, condition number <= 1e6)", (3, 3)),
        *axis_param_vars(Params, "tau", "1/s", "sliding-surface gain tau, {axis}", AXES_ATT),
        *axis_param_vars(Params, "k1", "rad/s2", "tanh reaching gain k1, {axis}", AXES_ATT),
        *axis_param_vars(Params, "k2", "s/rad", "tanh slope k2 (tanh(k2*s2)), {axis}", AXES_ATT),
        *axis_param_vars(Params, "k3", "rad/s2", "sign reaching gain k3, {axis}", AXES_ATT),
        *parameter_vars(Params, (
            ("E3_max", "rad", "attitude-error limit of sat_L and H1"),
            ("td_bandwidth", "rad/s", "bandwidth r of the tracking differentiator"),
        )),
    )  # fmt: skip

    def make_law(self, params):
        return mfismc.make_law(params)

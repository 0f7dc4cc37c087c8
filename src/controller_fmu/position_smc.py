"""PositionSMC FMU: the conventional position sliding-mode baseline (SPEC §6, §9)."""

from controller_fmu.laws import smc
from controller_fmu.laws.common import (
    POSITION_INPUTS,
    POSITION_OUTPUTS,
    axis_param_vars,
    param_var,
    port_vars,
)
from fmu_base.slave import QuadSlave

P = smc.PositionSMCParams


class PositionSMC(QuadSlave):
    """Conventional SMC: s = ė + λe, a = ẍd + λė + k·sat(s/φ_b) per world axis."""

    DESCRIPTION = (
        "Conventional position sliding-mode baseline (linear surface, boundary layer, "
        "no state constraint, no RBFNN): thrust and desired roll/pitch"
    )
    INPUTS = port_vars(POSITION_INPUTS)
    OUTPUTS = port_vars(POSITION_OUTPUTS, interval=True)
    PARAMETERS = (
        *axis_param_vars(P, "lam", "1/s", "sliding-surface slope lambda, {axis}"),
        *axis_param_vars(P, "k", "m/s2", "switching (reaching) gain, {axis}"),
        *axis_param_vars(P, "phi", "m/s", "boundary-layer half-width of sat(s/phi), {axis}"),
        param_var(P, "m_nom", "kg", "nominal vehicle mass known to the controller"),
        param_var(P, "g", "m/s2", "gravitational acceleration fed forward"),
        param_var(P, "tilt_max", "rad", "limit of the desired roll and pitch angles"),
    )

    def make_law(self, params):
        return smc.make_law(params)

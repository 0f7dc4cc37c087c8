"""PositionSMC FMU: the conventional position sliding-mode baseline.

Law: docs/controllers.md#conventional-smc; ports: docs/ports.md#roles-and-ports.
"""

from controller_fmu.laws import smc
from controller_fmu.laws.common import axis_param_vars
from controller_fmu.position_slave import NOMINAL_PARAMETERS, PositionSlave

Params = smc.PositionSMCParams


class PositionSMC(PositionSlave):
    """Conventional SMC: s = ė + λe, a = ẍd + λė + k·sat(s/φ_b) per world axis."""

    DESCRIPTION = (
        "Conventional position sliding-mode baseline (linear surface, boundary layer, "
        "no state constraint, no RBFNN): thrust and desired roll/pitch"
    )
    PARAMETERS = (
        *axis_param_vars(Params, "lam", "1/s", "sliding-surface slope lambda, {axis}"),
        *axis_param_vars(Params, "k", "m/s2", "switching (reaching) gain, {axis}"),
        *axis_param_vars(Params, "phi", "m/s", "boundary-layer half-width of sat(s/phi), {axis}"),
        *NOMINAL_PARAMETERS,
    )

    def make_law(self, params):
        return smc.make_law(params)

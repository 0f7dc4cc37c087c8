"""PositionBS FMU: the position backstepping baseline.

Law: docs/controllers.md#backstepping; ports: docs/ports.md#roles-and-ports.
"""

from controller_fmu.laws import backstepping
from controller_fmu.laws.common import axis_param_vars
from controller_fmu.position_slave import NOMINAL_PARAMETERS, PositionSlave

Params = backstepping.PositionBSParams


class PositionBS(PositionSlave):
    """Backstepping: a = ẍd + c1·(ẋd − ẋ) + z1 + c2·z2 per world axis."""

    DESCRIPTION = (
        "Position backstepping baseline on the nominal double integrator: thrust and "
        "desired roll/pitch from the reference and world position/velocity"
    )
    PARAMETERS = (
        *axis_param_vars(Params, "c1", "1/s", "first backstepping gain (virtual velocity), {axis}"),
        *axis_param_vars(Params, "c2", "1/s", "second backstepping gain (velocity error), {axis}"),
        *NOMINAL_PARAMETERS,
    )

    def make_law(self, params):
        return backstepping.make_law(params)

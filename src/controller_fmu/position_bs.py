"""PositionBS FMU: the position backstepping baseline (SPEC §6, §9)."""

from controller_fmu.laws import backstepping
from controller_fmu.laws.common import (
    POSITION_INPUTS,
    POSITION_OUTPUTS,
    axis_param_vars,
    param_var,
    port_vars,
)
from fmu_base.slave import QuadSlave

P = backstepping.PositionBSParams


class PositionBS(QuadSlave):
    """Backstepping: a = ẍd + c1·(ẋd − ẋ) + z1 + c2·z2 per world axis."""

    DESCRIPTION = (
        "Position backstepping baseline on the nominal double integrator: thrust and "
        "desired roll/pitch from the reference and world position/velocity"
    )
    INPUTS = port_vars(POSITION_INPUTS)
    OUTPUTS = port_vars(POSITION_OUTPUTS, interval=True)
    PARAMETERS = (
        *axis_param_vars(P, "c1", "1/s", "first backstepping gain (virtual velocity), {axis}"),
        *axis_param_vars(P, "c2", "1/s", "second backstepping gain (velocity error), {axis}"),
        param_var(P, "m_nom", "kg", "nominal vehicle mass known to the controller"),
        param_var(P, "g", "m/s2", "gravitational acceleration fed forward"),
        param_var(P, "tilt_max", "rad", "limit of the desired roll and pitch angles"),
    )

    def make_law(self, params):
        return backstepping.make_law(params)

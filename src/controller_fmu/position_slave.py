"""What every position-controller FMU shares: its ports and the nominal-model parameters.

Every position controller (PositionASMC and the baselines PositionPID, PositionBS,
PositionSMC) reads the trajectory's outputs and the vehicle's world position and
velocity, and writes the thrust and desired roll/pitch, so an assembly swaps one for
another by file name alone (docs/ports.md, "Roles and ports"). The baselines also
declare the same three nominal-model parameters last (:data:`NOMINAL_PARAMETERS`,
defaults from :class:`controller_fmu.laws.common.NominalModel`).
"""

from __future__ import annotations

from controller_fmu.laws.common import POSITION_INPUTS, POSITION_OUTPUTS, NominalModel, port_vars
from fmu_base.ports import parameter_var
from fmu_base.slave import QuadSlave

#: ``m_nom``, ``g``, ``tilt_max`` as every position baseline declares them (after its gains)
NOMINAL_PARAMETERS = (
    parameter_var(NominalModel, "m_nom", "kg", "nominal vehicle mass known to the controller"),
    parameter_var(NominalModel, "g", "m/s2", "gravitational acceleration fed forward"),
    parameter_var(NominalModel, "tilt_max", "rad", "limit of the desired roll and pitch angles"),
)


class PositionSlave(QuadSlave):
    """Base of the position-controller FMUs: the common inputs and outputs.

    Subclasses set ``DESCRIPTION``, ``PARAMETERS`` and ``make_law`` (and may extend
    ``OUTPUTS``).
    """

    INPUTS = port_vars(POSITION_INPUTS)
    OUTPUTS = port_vars(POSITION_OUTPUTS, interval=True)

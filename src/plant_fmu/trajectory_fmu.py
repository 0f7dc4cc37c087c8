"""FMU script ``Trajectory``: the reference trajectories of
docs/trajectories.md.

The law is :class:`plant_fmu.trajectory.TrajectoryLaw`; this script only
declares the variables. The module name ``trajectory_fmu`` is the FMU's script
name and must stay unique among the FMUs
(docs/tools.md#shared-interpreter).
"""

from __future__ import annotations

from fmu_base.ports import parameter_vars, real_var
from fmu_base.slave import QuadSlave
from plant_fmu.trajectory import TrajectoryLaw, TrajectoryParams, evaluate

_DEFAULTS = TrajectoryParams()
_Y0 = evaluate(0.0, _DEFAULTS)


class Trajectory(QuadSlave):
    """Reference position, velocity, acceleration and yaw with its derivatives."""

    DESCRIPTION = (
        "Reference trajectory of An, Zhou & Wang (2024) and variants: shape 0 circle "
        "(paper, default), 1 figure-of-eight (Gerono), 2 upward spiral, 3 hover, 4 step "
        "(quintic blend); analytic first and second derivatives; values at t_{k+1} after "
        "doStep(t_k, h)."
    )

    INPUTS = ()

    OUTPUTS = (
        real_var("xd", "m", "Reference world position x", _Y0[0]),
        real_var("yd", "m", "Reference world position y", _Y0[1]),
        real_var("zd", "m", "Reference world position z (altitude)", _Y0[2]),
        real_var("vxd", "m/s", "Reference world velocity x", _Y0[3]),
        real_var("vyd", "m/s", "Reference world velocity y", _Y0[4]),
        real_var("vzd", "m/s", "Reference world velocity z", _Y0[5]),
        real_var("axd", "m/s2", "Reference world acceleration x", _Y0[6]),
        real_var("ayd", "m/s2", "Reference world acceleration y", _Y0[7]),
        real_var("azd", "m/s2", "Reference world acceleration z", _Y0[8]),
        real_var("psid", "rad", "Reference yaw angle", _Y0[9]),
        real_var("dpsid", "rad/s", "Reference yaw rate d(psid)/dt", _Y0[10]),
        real_var("ddpsid", "rad/s2", "Reference yaw acceleration d2(psid)/dt2", _Y0[11]),
    )

    PARAMETERS = parameter_vars(
        TrajectoryParams,
        (
            ("shape", "1", "0 circle, 1 figure-of-eight, 2 upward spiral, 3 hover, 4 step"),
            ("period", "s", "Period of circle, eight, spiral and yaw (omega = 2*pi/period)"),
            ("radius", "m", "Circle and spiral radius; half-width A of the eight"),
            ("z_amp", "m", "Circle's vertical amplitude: zd = cz - z_amp*cos(omega*t)"),
            ("cx", "m", "Centre x (circle, eight, spiral); hover point; step start"),
            ("cy", "m", "Centre y (circle, eight, spiral); hover point; step start"),
            ("cz", "m", "Centre z (circle, eight); spiral start height; hover; step start"),
            ("psi_amp", "rad", "Yaw amplitude: psid = psi_c + psi_amp*sin(omega*t)"),
            ("psi_c", "rad", "Yaw offset; the constant yaw of hover and step"),
            ("vz", "m/s", "Climb rate of the upward spiral"),
            ("x_end", "m", "Step end point x"),
            ("y_end", "m", "Step end point y"),
            ("z_end", "m", "Step end point z"),
            ("t_step", "s", "Time the step's quintic blend starts"),
            ("t_blend", "s", "Duration of the step's quintic blend (> 0)"),
        ),
    )  # fmt: skip

    def make_law(self, params):
        """The law for the parameter values set by the master (ValueError if bad)."""
        return TrajectoryLaw(TrajectoryParams(**params))

"""FMU script ``Trajectory``: the reference trajectories of SPEC §3.

The law is :class:`plant_fmu.trajectory.TrajectoryLaw`; this script only
declares the variables. The module name ``trajectory_fmu`` is the FMU's script
name and must stay unique among the FMUs (SPEC §10).
"""

from __future__ import annotations

from fmu_base.ports import I, R
from fmu_base.slave import QuadSlave
from plant_fmu.trajectory import TrajectoryLaw, TrajectoryParams, evaluate

_P = TrajectoryParams()
_Y0 = evaluate(0.0, _P)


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
        R("xd", "m", "Reference world position x", _Y0[0]),
        R("yd", "m", "Reference world position y", _Y0[1]),
        R("zd", "m", "Reference world position z (altitude)", _Y0[2]),
        R("vxd", "m/s", "Reference world velocity x", _Y0[3]),
        R("vyd", "m/s", "Reference world velocity y", _Y0[4]),
        R("vzd", "m/s", "Reference world velocity z", _Y0[5]),
        R("axd", "m/s2", "Reference world acceleration x", _Y0[6]),
        R("ayd", "m/s2", "Reference world acceleration y", _Y0[7]),
        R("azd", "m/s2", "Reference world acceleration z", _Y0[8]),
        R("psid", "rad", "Reference yaw angle", _Y0[9]),
        R("dpsid", "rad/s", "Reference yaw rate d(psid)/dt", _Y0[10]),
        R("ddpsid", "rad/s2", "Reference yaw acceleration d2(psid)/dt2", _Y0[11]),
    )

    PARAMETERS = (
        I("shape", "0 circle, 1 figure-of-eight, 2 upward spiral, 3 hover, 4 step", _P.shape),
        R("period", "s", "Period of circle, eight, spiral and yaw (omega = 2*pi/period)",
          _P.period),
        R("radius", "m", "Circle and spiral radius; half-width A of the eight", _P.radius),
        R("z_amp", "m", "Circle's vertical amplitude: zd = cz - z_amp*cos(omega*t)", _P.z_amp),
        R("cx", "m", "Centre x (circle, eight, spiral); hover point; step start", _P.cx),
        R("cy", "m", "Centre y (circle, eight, spiral); hover point; step start", _P.cy),
        R("cz", "m", "Centre z (circle, eight); spiral start height; hover; step start", _P.cz),
        R("psi_amp", "rad", "Yaw amplitude: psid = psi_c + psi_amp*sin(omega*t)", _P.psi_amp),
        R("psi_c", "rad", "Yaw offset; the constant yaw of hover and step", _P.psi_c),
        R("vz", "m/s", "Climb rate of the upward spiral", _P.vz),
        R("x_end", "m", "Step end point x", _P.x_end),
        R("y_end", "m", "Step end point y", _P.y_end),
        R("z_end", "m", "Step end point z", _P.z_end),
        R("t_step", "s", "Time the step's quintic blend starts", _P.t_step),
        R("t_blend", "s", "Duration of the step's quintic blend (> 0)", _P.t_blend),
    )  # fmt: skip

    def make_law(self, params):
        """The law for the parameter values set by the master (ValueError if bad)."""
        return TrajectoryLaw(TrajectoryParams(**params))

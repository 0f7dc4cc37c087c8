"""FMU script ``QuadrotorPlant``: the quadrotor of SPEC §2 (eqs. 1-5), RK4 inside doStep.

The law is :class:`plant_fmu.dynamics.QuadrotorPlantLaw`; this script only
declares the variables (SPEC §9 names). The module name ``quadrotor_plant``
is the FMU's script name and must stay unique among the FMUs (SPEC §10).
"""

from __future__ import annotations

from fmu_base.ports import I, R
from fmu_base.slave import QuadSlave
from plant_fmu.dynamics import PlantParams, QuadrotorPlantLaw

_P = PlantParams()


class QuadrotorPlant(QuadSlave):
    """Quadrotor plant: rotor allocation with clipping, rigid-body dynamics, noisy sensors."""

    DESCRIPTION = (
        "Quadrotor of An, Zhou & Wang (2024), eqs. (1)-(5), z-up world frame, ZYX Euler "
        "angles; thrust and torques allocated to rotor speeds clipped to [0, w_max], "
        "drag, disturbances d1 (body, sinusoidal) and d2, Gaussian attitude/rate "
        "measurement noise; fixed-step RK4 inside each communication step."
    )

    INPUTS = (
        R("T", "N", "Commanded total thrust along body z, held over the step", _P.m * _P.g),
        R("Mx", "N.m", "Commanded roll torque about body x, held over the step"),
        R("My", "N.m", "Commanded pitch torque about body y, held over the step"),
        R("Mz", "N.m", "Commanded yaw torque about body z, held over the step"),
    )

    OUTPUTS = (
        R("x", "m", "World position x (true)", _P.x0),
        R("y", "m", "World position y (true)", _P.y0),
        R("z", "m", "World position z, altitude, z up (true)", _P.z0),
        R("vx", "m/s", "World velocity x, R*[u,v,w] (true)"),
        R("vy", "m/s", "World velocity y, R*[u,v,w] (true)"),
        R("vz", "m/s", "World velocity z, R*[u,v,w] (true)"),
        R("u", "m/s", "Body velocity along body x (true)", _P.u0),
        R("v", "m/s", "Body velocity along body y (true)", _P.v0),
        R("w", "m/s", "Body velocity along body z (true)", _P.w0),
        R("phi", "rad", "Roll angle, ZYX Euler (true)", _P.phi0),
        R("theta", "rad", "Pitch angle, ZYX Euler (true)", _P.theta0),
        R("psi", "rad", "Yaw angle, ZYX Euler, not wrapped (true)", _P.psi0),
        R("p", "rad/s", "Body roll rate (true)", _P.p0),
        R("q", "rad/s", "Body pitch rate (true)", _P.q0),
        R("r", "rad/s", "Body yaw rate (true)", _P.r0),
        R("phi_m", "rad", "Measured roll angle: phi + N(0, noise_std^2)", _P.phi0),
        R("theta_m", "rad", "Measured pitch angle: theta + N(0, noise_std^2)", _P.theta0),
        R("psi_m", "rad", "Measured yaw angle: psi + N(0, noise_std^2)", _P.psi0),
        R("p_m", "rad/s", "Measured roll rate: p + N(0, noise_std_rate^2)", _P.p0),
        R("q_m", "rad/s", "Measured pitch rate: q + N(0, noise_std_rate^2)", _P.q0),
        R("r_m", "rad/s", "Measured yaw rate: r + N(0, noise_std_rate^2)", _P.r0),
        R("w1", "rad/s", "Rotor 1 speed (rear, -x, CCW) over the last step; RMS with motor lag",
          _P.hover_speed, interval=True),
        R("w2", "rad/s", "Rotor 2 speed (right, -y, CW) over the last step; RMS with motor lag",
          _P.hover_speed, interval=True),
        R("w3", "rad/s", "Rotor 3 speed (front, +x, CCW) over the last step; RMS with motor lag",
          _P.hover_speed, interval=True),
        R("w4", "rad/s", "Rotor 4 speed (left, +y, CW) over the last step; RMS with motor lag",
          _P.hover_speed, interval=True),
        R("T_act", "N", "Thrust applied over the last step (after clipping; mean with lag)",
          _P.m * _P.g, interval=True),
        R("Mx_act", "N.m", "Roll torque applied over the last step (after clipping; mean with "
          "lag)", interval=True),
        R("My_act", "N.m", "Pitch torque applied over the last step (after clipping; mean "
          "with lag)", interval=True),
        R("Mz_act", "N.m", "Yaw torque applied over the last step (after clipping; mean with "
          "lag)", interval=True),
        R("saturated", "1", "1 if any commanded rotor speed was clipped to [0, w_max] in the "
          "last step, else 0", interval=True),
    )  # fmt: skip

    PARAMETERS = (
        R("m", "kg", "Mass", _P.m),
        R("b", "N.s2/rad2", "Thrust factor: rotor thrust b*w^2", _P.b),
        R("k", "N.m.s2/rad2", "Reactive torque factor: rotor torque k*w^2", _P.k),
        R("l", "m", "Arm length, centre of gravity to rotor", _P.l),
        R("Jx", "kg.m2", "Moment of inertia about body x", _P.Jx),
        R("Jy", "kg.m2", "Moment of inertia about body y", _P.Jy),
        R("Jz", "kg.m2", "Moment of inertia about body z", _P.Jz),
        R("Dx", "N.s2/m2", "Air drag coefficient, world x: force -Dx*vx*|vx|", _P.Dx),
        R("Dy", "N.s2/m2", "Air drag coefficient, world y: force -Dy*vy*|vy|", _P.Dy),
        R("Dz", "N.s2/m2", "Air drag coefficient, world z: force -Dz*vz*|vz|", _P.Dz),
        R("w_max", "rad/s", "Maximum rotor speed (w_i^2 clipped to [0, w_max^2])", _P.w_max),
        R("g", "m/s2", "Gravitational acceleration", _P.g),
        R("tau_motor", "s", "First-order motor time constant; 0 = no motor lag", _P.tau_motor),
        I("n_substeps", "RK4 sub-steps per communication step; 0 = auto (sub-step <= 1 ms)",
          _P.n_substeps),
        R("x0", "m", "Initial world position x", _P.x0),
        R("y0", "m", "Initial world position y", _P.y0),
        R("z0", "m", "Initial world position z (altitude)", _P.z0),
        R("u0", "m/s", "Initial body velocity u", _P.u0),
        R("v0", "m/s", "Initial body velocity v", _P.v0),
        R("w0", "m/s", "Initial body velocity w", _P.w0),
        R("phi0", "rad", "Initial roll angle", _P.phi0),
        R("theta0", "rad", "Initial pitch angle (|theta0| < 1.4)", _P.theta0),
        R("psi0", "rad", "Initial yaw angle", _P.psi0),
        R("p0", "rad/s", "Initial roll rate", _P.p0),
        R("q0", "rad/s", "Initial pitch rate", _P.q0),
        R("r0", "rad/s", "Initial yaw rate", _P.r0),
        R("d1x_amp", "m/s2", "Amplitude of disturbance d1 on body x acceleration", _P.d1x_amp),
        R("d1y_amp", "m/s2", "Amplitude of disturbance d1 on body y acceleration", _P.d1y_amp),
        R("d1z_amp", "m/s2", "Amplitude of disturbance d1 on body z acceleration", _P.d1z_amp),
        R("d1_freq", "rad/s", "Angular frequency of d1 = amp*sin(d1_freq*t + d1_phase)",
          _P.d1_freq),
        R("d1_phase", "rad", "Phase of d1 = amp*sin(d1_freq*t + d1_phase)", _P.d1_phase),
        R("d2x", "rad/s2", "Constant disturbance d2 on the roll acceleration", _P.d2x),
        R("d2y", "rad/s2", "Constant disturbance d2 on the pitch acceleration", _P.d2y),
        R("d2z", "rad/s2", "Constant disturbance d2 on the yaw acceleration", _P.d2z),
        R("noise_std", "rad", "Std of Gaussian noise on the measured attitude; 0 = off",
          _P.noise_std),
        R("noise_std_rate", "rad/s", "Std of Gaussian noise on the measured rates; 0 = off",
          _P.noise_std_rate),
        I("seed", "Seed of the measurement-noise generator (numpy default_rng)", _P.seed),
    )  # fmt: skip

    def make_law(self, params):
        """The law for the parameter values set by the master (ValueError if bad)."""
        return QuadrotorPlantLaw(PlantParams(**params))

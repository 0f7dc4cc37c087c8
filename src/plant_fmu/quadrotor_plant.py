"""FMU script ``QuadrotorPlant``: the quadrotor (eqs. 1-5), RK4 inside doStep.

Model: docs/model.md.

The law is :class:`plant_fmu.dynamics.QuadrotorPlantLaw`; this script only
declares the variables (names: docs/ports.md). The module name ``quadrotor_plant``
is the FMU's script name and must stay unique among the FMUs
(docs/tools.md#shared-interpreter).
"""

from __future__ import annotations

from fmu_base.ports import parameter_vars, real_var
from fmu_base.slave import QuadSlave
from plant_fmu.dynamics import PlantParams, QuadrotorPlantLaw

_DEFAULTS = PlantParams()
#: hover thrust m g and hover rotor speed of the default plant (t0 values of T and w1..w4)
_HOVER_T = _DEFAULTS.m * _DEFAULTS.g
_HOVER_W = _DEFAULTS.hover_speed


class QuadrotorPlant(QuadSlave):
    """Quadrotor plant: rotor allocation with clipping, rigid-body dynamics, noisy sensors."""

    DESCRIPTION = (
        "Quadrotor of An, Zhou & Wang (2024), eqs. (1)-(5), z-up world frame, ZYX Euler "
        "angles; thrust and torques allocated to rotor speeds clipped to [0, w_max], "
        "drag, disturbances d1 (body, sinusoidal) and d2, external disturbance inputs "
        "(world force Fd, body torque Md), Gaussian attitude/rate "
        "measurement noise; fixed-step RK4 inside each communication step."
    )

    INPUTS = (
        real_var("T", "N", "Commanded total thrust along body z, held over the step", _HOVER_T),
        real_var("Mx", "N.m", "Commanded roll torque about body x, held over the step"),
        real_var("My", "N.m", "Commanded pitch torque about body y, held over the step"),
        real_var("Mz", "N.m", "Commanded yaw torque about body z, held over the step"),
        real_var("Fd_x", "N", "External disturbance force along world x, held over the step"),
        real_var("Fd_y", "N", "External disturbance force along world y, held over the step"),
        real_var("Fd_z", "N", "External disturbance force along world z (up), held over the "
                 "step"),
        real_var("Md_x", "N.m", "External disturbance torque about body x, held over the step"),
        real_var("Md_y", "N.m", "External disturbance torque about body y, held over the step"),
        real_var("Md_z", "N.m", "External disturbance torque about body z, held over the step"),
    )

    OUTPUTS = (
        real_var("x", "m", "World position x (true)", _DEFAULTS.x0),
        real_var("y", "m", "World position y (true)", _DEFAULTS.y0),
        real_var("z", "m", "World position z, altitude, z up (true)", _DEFAULTS.z0),
        real_var("vx", "m/s", "World velocity x, R*[u,v,w] (true)"),
        real_var("vy", "m/s", "World velocity y, R*[u,v,w] (true)"),
        real_var("vz", "m/s", "World velocity z, R*[u,v,w] (true)"),
        real_var("u", "m/s", "Body velocity along body x (true)", _DEFAULTS.u0),
        real_var("v", "m/s", "Body velocity along body y (true)", _DEFAULTS.v0),
        real_var("w", "m/s", "Body velocity along body z (true)", _DEFAULTS.w0),
        real_var("phi", "rad", "Roll angle, ZYX Euler (true)", _DEFAULTS.phi0),
        real_var("theta", "rad", "Pitch angle, ZYX Euler (true)", _DEFAULTS.theta0),
        real_var("psi", "rad", "Yaw angle, ZYX Euler, not wrapped (true)", _DEFAULTS.psi0),
        real_var("p", "rad/s", "Body roll rate (true)", _DEFAULTS.p0),
        real_var("q", "rad/s", "Body pitch rate (true)", _DEFAULTS.q0),
        real_var("r", "rad/s", "Body yaw rate (true)", _DEFAULTS.r0),
        real_var("phi_m", "rad", "Measured roll angle: phi + N(0, noise_std^2)", _DEFAULTS.phi0),
        real_var("theta_m", "rad", "Measured pitch angle: theta + N(0, noise_std^2)",
                 _DEFAULTS.theta0),
        real_var("psi_m", "rad", "Measured yaw angle: psi + N(0, noise_std^2)", _DEFAULTS.psi0),
        real_var("p_m", "rad/s", "Measured roll rate: p + N(0, noise_std_rate^2)", _DEFAULTS.p0),
        real_var("q_m", "rad/s", "Measured pitch rate: q + N(0, noise_std_rate^2)", _DEFAULTS.q0),
        real_var("r_m", "rad/s", "Measured yaw rate: r + N(0, noise_std_rate^2)", _DEFAULTS.r0),
        real_var("w1", "rad/s", "Rotor 1 speed (rear, -x, CCW) over the last step; RMS with "
                 "motor lag", _HOVER_W, interval=True),
        real_var("w2", "rad/s", "Rotor 2 speed (right, -y, CW) over the last step; RMS with "
                 "motor lag", _HOVER_W, interval=True),
        real_var("w3", "rad/s", "Rotor 3 speed (front, +x, CCW) over the last step; RMS with "
                 "motor lag", _HOVER_W, interval=True),
        real_var("w4", "rad/s", "Rotor 4 speed (left, +y, CW) over the last step; RMS with "
                 "motor lag", _HOVER_W, interval=True),
        real_var("T_act", "N", "Thrust applied over the last step (after clipping; mean with lag)",
                 _HOVER_T, interval=True),
        real_var("Mx_act", "N.m", "Roll torque applied over the last step (after clipping; mean "
                 "with lag)", interval=True),
        real_var("My_act", "N.m", "Pitch torque applied over the last step (after clipping; mean "
                 "with lag)", interval=True),
        real_var("Mz_act", "N.m", "Yaw torque applied over the last step (after clipping; mean "
                 "with lag)", interval=True),
        real_var("saturated", "1", "1 if any commanded rotor speed was clipped to [0, w_max] in "
                 "the last step, else 0", interval=True),
    )  # fmt: skip

    PARAMETERS = parameter_vars(
        PlantParams,
        (
            ("m", "kg", "Mass"),
            ("b", "N.s2/rad2", "Thrust factor: rotor thrust b*w^2"),
            ("k", "N.m.s2/rad2", "Reactive torque factor: rotor torque k*w^2"),
            ("l", "m", "Arm length, centre of gravity to rotor"),
            ("Jx", "kg.m2", "Moment of inertia about body x"),
            ("Jy", "kg.m2", "Moment of inertia about body y"),
            ("Jz", "kg.m2", "Moment of inertia about body z"),
            ("Dx", "N.s2/m2", "Air drag coefficient, world x: force -Dx*vx*|vx|"),
            ("Dy", "N.s2/m2", "Air drag coefficient, world y: force -Dy*vy*|vy|"),
            ("Dz", "N.s2/m2", "Air drag coefficient, world z: force -Dz*vz*|vz|"),
            ("w_max", "rad/s", "Maximum rotor speed (w_i^2 clipped to [0, w_max^2])"),
            ("g", "m/s2", "Gravitational acceleration"),
            ("tau_motor", "s", "First-order motor time constant; 0 = no motor lag"),
            ("n_substeps", "1",
             "RK4 sub-steps per communication step; 0 = auto (sub-step <= 1 ms)"),
            ("x0", "m", "Initial world position x"),
            ("y0", "m", "Initial world position y"),
            ("z0", "m", "Initial world position z (altitude)"),
            ("u0", "m/s", "Initial body velocity u"),
            ("v0", "m/s", "Initial body velocity v"),
            ("w0", "m/s", "Initial body velocity w"),
            ("phi0", "rad", "Initial roll angle"),
            ("theta0", "rad", "Initial pitch angle (|theta0| < 1.4)"),
            ("psi0", "rad", "Initial yaw angle"),
            ("p0", "rad/s", "Initial roll rate"),
            ("q0", "rad/s", "Initial pitch rate"),
            ("r0", "rad/s", "Initial yaw rate"),
            ("d1x_amp", "m/s2", "Amplitude of disturbance d1 on body x acceleration"),
            ("d1y_amp", "m/s2", "Amplitude of disturbance d1 on body y acceleration"),
            ("d1z_amp", "m/s2", "Amplitude of disturbance d1 on body z acceleration"),
            ("d1_freq", "rad/s", "Angular frequency of d1 = amp*sin(d1_freq*t + d1_phase)"),
            ("d1_phase", "rad", "Phase of d1 = amp*sin(d1_freq*t + d1_phase)"),
            ("d2x", "rad/s2", "Constant disturbance d2 on the roll acceleration"),
            ("d2y", "rad/s2", "Constant disturbance d2 on the pitch acceleration"),
            ("d2z", "rad/s2", "Constant disturbance d2 on the yaw acceleration"),
            ("noise_std", "rad", "Std of Gaussian noise on the measured attitude; 0 = off"),
            ("noise_std_rate", "rad/s", "Std of Gaussian noise on the measured rates; 0 = off"),
            ("seed", "1", "Seed of the measurement-noise generator (numpy default_rng)"),
        ),
    )  # fmt: skip

    def make_law(self, params):
        """The law for the parameter values set by the master (ValueError if bad)."""
        return QuadrotorPlantLaw(PlantParams(**params))

"""The plant's external disturbance inputs Fd (world force) and Md (body torque):
docs/model.md#external-disturbance-inputs, docs/ports.md, docs/timing.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from plant_fmu.dynamics import (
    COMMAND_INPUTS,
    DISTURBANCE_INPUTS,
    PlantParams,
    QuadrotorPlantLaw,
    derivatives,
    rk4_step,
)
from plant_fmu.quadrotor_plant import QuadrotorPlant

OUT = {n: i for i, n in enumerate(QuadrotorPlantLaw.OUTPUTS)}
ZERO6 = (0.0,) * 6


def test_ports_are_declared_once_with_units_and_zero_defaults():
    names = tuple(v.name for v in QuadrotorPlant.INPUTS)
    assert names == COMMAND_INPUTS + DISTURBANCE_INPUTS == QuadrotorPlantLaw.INPUTS
    by = {v.name: v for v in QuadrotorPlant.INPUTS}
    assert [by[n].unit for n in DISTURBANCE_INPUTS] == ["N"] * 3 + ["N.m"] * 3
    assert [by[n].start for n in DISTURBANCE_INPUTS] == [0.0] * 6


def test_derivatives_with_disturbance_match_matrix_reference():
    """The added terms against numpy: R^T Fd / m on the body acceleration, J^-1 Md on the
    angular acceleration, nothing else."""
    p = PlantParams(Dx=0.02, Dy=0.03, Dz=0.04, d2x=0.1, d2y=-0.2, d2z=0.3,
                    Jx=0.021, Jy=0.017, Jz=0.033)  # unequal, so an axis mix-up shows
    rng = np.random.default_rng(7)
    J = np.array([p.Jx, p.Jy, p.Jz])
    for _ in range(20):
        x = rng.uniform(-1, 1, 12)
        u = rng.uniform([5, -0.2, -0.2, -0.05], [25, 0.2, 0.2, 0.05])
        d = rng.uniform(-2, 2, 6)
        t = rng.uniform(0, 10)
        R = Rotation.from_euler("ZYX", [x[8], x[7], x[6]]).as_matrix()
        expect = np.zeros(12)
        expect[3:6] = R.T @ d[:3] / p.m
        expect[9:12] = d[3:] / J
        diff = np.subtract(derivatives(t, x, u, p, d), derivatives(t, x, u, p))
        assert_allclose(diff, expect, rtol=1e-10, atol=1e-13)


def test_zero_disturbance_is_bit_identical_to_none():
    p = PlantParams(tau_motor=0.02, noise_std=0.01, seed=4)
    a, b = QuadrotorPlantLaw(p), QuadrotorPlantLaw(p)
    rng = np.random.default_rng(3)
    for k in range(300):
        cmd = list(rng.uniform([10, -0.1, -0.1, -0.02], [20, 0.1, 0.1, 0.02]))
        assert a.step(k * 1e-3, 1e-3, cmd) == b.step(k * 1e-3, 1e-3, cmd + [0.0, -0.0, *ZERO6[2:]])
    x = p.initial_state()
    assert rk4_step(0.0, x, cmd, 1e-3, p) == rk4_step(0.0, x, cmd, 1e-3, p, ZERO6)


def test_world_force_accelerates_along_world_axes_whatever_the_yaw():
    """Level, hovering, yawed by 0.7 rad, no drag: a world force F gives v = F t / m along the
    world axes (the body velocities rotate with the yaw), and z stays put under Fd_z = 0."""
    p = PlantParams(phi0=0.0, theta0=0.0, psi0=0.7, d1x_amp=0.0, d1y_amp=0.0, d1z_amp=0.0,
                    Dx=0.0, Dy=0.0, Dz=0.0)
    law = QuadrotorPlantLaw(p)
    F = (0.6, -0.3, 0.0)
    u = [p.m * p.g, 0.0, 0.0, 0.0, *F, 0.0, 0.0, 0.0]
    for k in range(500):
        y = law.step(k * 1e-3, 1e-3, u)
    t = 0.5
    got = [y[OUT[n]] for n in ("vx", "vy", "vz", "x", "y", "z")]
    want = [F[0] / p.m * t, F[1] / p.m * t, 0.0,
            p.x0 + 0.5 * F[0] / p.m * t * t, p.y0 + 0.5 * F[1] / p.m * t * t, p.z0]
    assert_allclose(got, want, rtol=0, atol=1e-12)
    body = np.array([y[OUT[n]] for n in ("u", "v", "w")])
    assert_allclose(body, Rotation.from_euler("z", 0.7).as_matrix().T @ np.array(want[:3]),
                    rtol=0, atol=1e-12)


def test_body_torque_accelerates_the_rates():
    """Level and still: a body torque about z alone gives r = Md_z t / Jz and psi = r t / 2."""
    p = PlantParams(phi0=0.0, theta0=0.0, psi0=0.0, d1x_amp=0.0, d1y_amp=0.0, d1z_amp=0.0)
    law = QuadrotorPlantLaw(p)
    Mdz = 0.004
    u = [p.m * p.g, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, Mdz]
    for k in range(200):
        y = law.step(k * 1e-3, 1e-3, u)
    t = 0.2
    assert_allclose([y[OUT["r"]], y[OUT["psi"]], y[OUT["p"]], y[OUT["q"]]],
                    [Mdz / p.Jz * t, 0.5 * Mdz / p.Jz * t * t, 0.0, 0.0], rtol=1e-12, atol=1e-15)
    # the applied rotor torques do not include the disturbance (it is not the rotors')
    assert y[OUT["Mz_act"]] == pytest.approx(0.0, abs=1e-15)


def test_disturbance_is_held_over_the_step_like_the_commands():
    """One 10 ms step with Fd held equals ten 1 ms steps with the same Fd (RK4 sub-steps
    inside the step see the same value), and differs from a force that acts on half of it."""
    p = PlantParams()
    u = [15.0, 0.01, -0.02, 0.003, 1.0, -0.5, 0.7, 0.002, -0.001, 0.0005]
    a, b = QuadrotorPlantLaw(p), QuadrotorPlantLaw(p)
    ya = a.step(0.0, 0.01, u)
    for j in range(10):
        yb = b.step(j * 1e-3, 1e-3, u)
    assert_allclose(ya[:15], yb[:15], rtol=1e-12, atol=1e-14)
    c = QuadrotorPlantLaw(p)
    for j in range(10):
        yc = c.step(j * 1e-3, 1e-3, u if j < 5 else u[:4])
    assert not math.isclose(yc[OUT["vx"]], ya[OUT["vx"]], rel_tol=1e-3)

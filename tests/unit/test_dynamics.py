"""Unit tests of the quadrotor plant (docs/model.md; docs/ports.md): pure Python, no FMI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import trapezoid
from scipy.spatial.transform import Rotation

from fmu_base.slave import StepError
from plant_fmu.dynamics import (
    PlantParams,
    QuadrotorPlantLaw,
    allocate,
    allocation_matrix,
    derivatives,
    disturbance_d1,
    forward,
    rk4_step,
    rotation,
)
from plant_fmu.quadrotor_plant import QuadrotorPlant

OUT = {n: i for i, n in enumerate(QuadrotorPlantLaw.OUTPUTS)}

#: level, at rest, no disturbance
QUIET = dict(
    phi0=0.0, theta0=0.0, psi0=0.0, d1x_amp=0.0, d1y_amp=0.0, d1z_amp=0.0
)  # fmt: skip


def run(law, n, u, t0=0.0, h=1e-3):
    """n steps with the inputs u held; returns the list of output rows (after each step)."""
    rows = []
    t = t0
    for _ in range(n):
        rows.append(law.step(t, h, u))
        t += h
    return rows


# -- rotation ----------------------------------------------------------------


def test_rotation_matches_scipy_and_is_orthonormal():
    rng = np.random.default_rng(1)
    for phi, theta, psi in rng.uniform([-3, -1.4, -3], [3, 1.4, 3], size=(50, 3)):
        R = np.array(rotation(phi, theta, psi))
        ref = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        assert_allclose(R, ref, rtol=0, atol=1e-14)
        assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-14)
        assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-14)


def test_derivatives_match_matrix_reference():
    """The inlined right-hand side against a plain numpy transcription of docs/model.md,
    Plant dynamics."""
    p = PlantParams(Dx=0.02, Dy=0.03, Dz=0.04, d2x=0.1, d2y=-0.2, d2z=0.3)
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = rng.uniform(-1, 1, 12)
        u = rng.uniform([5, -0.2, -0.2, -0.05], [25, 0.2, 0.2, 0.05])
        t = rng.uniform(0, 10)
        R = Rotation.from_euler("ZYX", [x[8], x[7], x[6]]).as_matrix()
        x2, x4 = x[3:6], x[9:12]
        phi, th = x[6], x[7]
        x1d = R @ x2
        D = np.diag([p.Dx, p.Dy, p.Dz])
        d1 = np.array([p.d1x_amp, p.d1y_amp, p.d1z_amp]) * math.sin(p.d1_freq * t + p.d1_phase)
        x2d = (
            np.cross(x2, x4)  # f1 = [rv - qw, pw - ru, qu - pv]
            + (np.array([0, 0, u[0]]) - R.T @ D @ (x1d * np.abs(x1d))) / p.m
            - R.T @ np.array([0, 0, p.g])
            + d1
        )
        W = np.array(
            [
                [1, math.sin(phi) * math.tan(th), math.cos(phi) * math.tan(th)],
                [0, math.cos(phi), -math.sin(phi)],
                [0, math.sin(phi) / math.cos(th), math.cos(phi) / math.cos(th)],
            ]
        )
        pq, q, r = x4
        f2 = np.array(
            [
                (p.Jy - p.Jz) / p.Jx * q * r,
                (p.Jz - p.Jx) / p.Jy * pq * r,
                (p.Jx - p.Jy) / p.Jz * pq * q,
            ]
        )
        x4d = f2 + u[1:] / np.array([p.Jx, p.Jy, p.Jz]) + np.array([p.d2x, p.d2y, p.d2z])
        ref = np.concatenate([x1d, x2d, W @ x4, x4d])
        assert_allclose(derivatives(t, x, u, p), ref, rtol=1e-12, atol=1e-13)


def test_d1_acts_in_body_axes():
    p = PlantParams(phi0=0.3, theta0=-0.2, psi0=1.0)
    q = dataclasses.replace(p, d1x_amp=0.0, d1y_amp=0.0, d1z_amp=0.0)
    x = p.initial_state()
    u = (p.m * p.g, 0.0, 0.0, 0.0)
    t = 3.7
    diff = np.subtract(derivatives(t, x, u, p), derivatives(t, x, u, q))
    expect = np.zeros(12)
    expect[3:6] = disturbance_d1(t, p)
    assert_allclose(diff, expect, rtol=0, atol=1e-15)
    assert_allclose(expect[5], 0.03 * math.sin(0.5 * t + 50.0), rtol=1e-15, atol=0)


# -- simple flights ----------------------------------------------------------


def test_hover_stays_put():
    p = PlantParams(**QUIET)
    law = QuadrotorPlantLaw(p)
    y0 = law.initial_outputs(0.0)
    rows = run(law, 10_000, (p.m * p.g, 0.0, 0.0, 0.0))
    last = rows[-1]
    pos = [last[OUT[n]] for n in ("x", "y", "z")]
    assert_allclose(pos, [y0[OUT["x"]], y0[OUT["y"]], y0[OUT["z"]]], rtol=0, atol=1e-9)
    assert last[OUT["saturated"]] == 0.0
    assert_allclose(last[OUT["T_act"]], p.m * p.g, rtol=1e-14, atol=0)
    assert_allclose([last[OUT[f"w{i}"]] for i in range(1, 5)], [p.hover_speed] * 4, rtol=1e-14)


def test_free_fall():
    p = PlantParams(Dx=0.0, Dy=0.0, Dz=0.0, **QUIET)
    law = QuadrotorPlantLaw(p)
    h, n = 1e-3, 1000
    rows = run(law, n, (0.0, 0.0, 0.0, 0.0), h=h)
    t = np.arange(1, n + 1) * h
    z = np.array([r[OUT["z"]] for r in rows])
    vz = np.array([r[OUT["vz"]] for r in rows])
    assert_allclose(z, p.z0 - 0.5 * p.g * t**2, rtol=0, atol=1e-10)
    assert_allclose(vz, -p.g * t, rtol=0, atol=1e-10)
    assert_allclose([rows[-1][OUT["x"]], rows[-1][OUT["y"]]], [p.x0, p.y0], rtol=0, atol=1e-12)
    assert all(r[OUT["saturated"]] == 0.0 for r in rows)


def test_yaw_torque_gives_r_dot_mz_over_jz():
    p = PlantParams(**QUIET)
    law = QuadrotorPlantLaw(p)
    Mz = 0.01
    n, h = 500, 1e-3
    rows = run(law, n, (p.m * p.g, 0.0, 0.0, Mz), h=h)
    t = n * h
    last = rows[-1]
    assert_allclose(last[OUT["Mz_act"]], Mz, rtol=1e-12, atol=0)
    assert_allclose(last[OUT["r"]], Mz / p.Jz * t, rtol=1e-12, atol=0)
    assert_allclose(last[OUT["psi"]], 0.5 * Mz / p.Jz * t**2, rtol=1e-10, atol=0)
    assert_allclose([last[OUT[n]] for n in ("phi", "theta", "p", "q")], 0.0, rtol=0, atol=1e-15)
    assert_allclose([last[OUT[n]] for n in ("x", "y", "z")], [p.x0, p.y0, p.z0], atol=1e-12)


def test_world_velocity_is_r_times_body_velocity():
    p = PlantParams(u0=1.0, v0=-0.5, w0=0.3, phi0=0.2, theta0=-0.3, psi0=0.7)
    y = QuadrotorPlantLaw(p).initial_outputs(0.0)
    R = np.array(rotation(p.phi0, p.theta0, p.psi0))
    assert_allclose(
        [y[OUT["vx"]], y[OUT["vy"]], y[OUT["vz"]]], R @ [1.0, -0.5, 0.3], rtol=1e-14, atol=0
    )


def test_rk4_is_fourth_order():
    p = PlantParams(u0=1.0, p0=0.5, q0=-0.3, r0=0.2)
    x0, u = p.initial_state(), (16.0, 0.01, -0.02, 0.003)

    def integrate(n, T=0.2):
        x = x0
        for j in range(n):
            x = rk4_step(j * T / n, x, u, T / n, p)
        return np.array(x)

    ref = integrate(400)
    e1 = np.max(np.abs(integrate(10) - ref))
    e2 = np.max(np.abs(integrate(20) - ref))
    assert 12.0 < e1 / e2 < 20.0  # 2^4 = 16


def test_substeps_auto_and_explicit_agree():
    p = PlantParams()
    a = QuadrotorPlantLaw(p)  # auto: 10 sub-steps for h = 10 ms
    b = QuadrotorPlantLaw(dataclasses.replace(p, n_substeps=10))
    c = QuadrotorPlantLaw(p)
    u = (15.0, 0.001, -0.002, 0.0005)
    ya = a.step(0.0, 0.01, u)
    assert ya == b.step(0.0, 0.01, u)
    for j in range(10):
        yc = c.step(j * 1e-3, 1e-3, u)
    assert_allclose(ya[:15], yc[:15], rtol=0, atol=1e-15)


# -- actuation ---------------------------------------------------------------


def test_allocation_matrix_is_specs():
    p = PlantParams()
    b, k, lb = p.b, p.k, p.l * p.b
    A = [[b, b, b, b], [0, -lb, 0, lb], [lb, 0, -lb, 0], [-k, k, -k, k]]
    assert_allclose(allocation_matrix(p), A, rtol=0, atol=0)


@pytest.mark.parametrize("i", [0, 1, 2, 3])
def test_each_rotor_torque_sign_matches_layout(i):
    """Rotor 1 at -x, 2 at -y, 3 at +x, 4 at +y; 1 and 3 counter-clockwise from above."""
    p = PlantParams(**QUIET)
    pos = [(-p.l, 0, 0), (0, -p.l, 0), (p.l, 0, 0), (0, p.l, 0)][i]
    spin = [+1, -1, +1, -1][i]  # +1: CCW seen from above (angular momentum +z)
    w2 = [0.0] * 4
    w2[i] = 3.0e5
    thrust = p.b * w2[i]
    # lift at the rotor's position, and the reaction to the rotor's drag torque
    expect_M = np.cross(pos, [0, 0, thrust]) + [0, 0, -spin * p.k * w2[i]]
    T, Mx, My, Mz = forward(w2, p)
    assert_allclose(T, thrust, rtol=1e-15)
    assert_allclose([Mx, My, Mz], expect_M, rtol=1e-14, atol=1e-18)
    assert np.sign(Mz) == -spin
    # and the body responds with angular accelerations of those signs
    xd = derivatives(0.0, p.initial_state(), (T, Mx, My, Mz), p)
    assert_allclose(xd[9:12], np.array([Mx / p.Jx, My / p.Jy, Mz / p.Jz]), rtol=1e-14)
    # allocation inverts forward
    w2a, *act, sat = allocate(T, Mx, My, Mz, p)
    assert_allclose(w2a, w2, rtol=0, atol=1e-9)
    assert not sat


def test_allocation_roundtrip_unclipped():
    p = PlantParams()
    cmd = (14.0, 0.05, -0.04, 0.01)
    w2, T, Mx, My, Mz, sat = allocate(*cmd, p)
    assert not sat
    assert_allclose([T, Mx, My, Mz], cmd, rtol=1e-12, atol=1e-15)
    assert_allclose(np.array(allocation_matrix(p)) @ w2, cmd, rtol=1e-12, atol=1e-15)


def test_thrust_beyond_w_max_saturates():
    p = PlantParams()
    T_max = 4 * p.b * p.w_max**2
    w2, T, Mx, My, Mz, sat = allocate(1.2 * T_max, 0.0, 0.0, 0.0, p)
    assert sat
    assert_allclose(w2, [p.w_max**2] * 4, rtol=0, atol=0)
    assert_allclose(T, T_max, rtol=1e-14)
    # negative squared speeds clip to 0
    w2, T, *_, sat = allocate(-1.0, 0.0, 0.0, 0.0, p)
    assert sat and T == 0.0 and w2 == (0.0,) * 4
    # a large torque at hover thrust clips one pair of rotors
    w2, T, Mx, *_, sat = allocate(p.m * p.g, 2.0, 0.0, 0.0, p)
    assert sat and Mx < 2.0 and min(w2) == 0.0
    # and the law reports it
    law = QuadrotorPlantLaw(p)
    y = law.step(0.0, 1e-3, (1.2 * T_max, 0.0, 0.0, 0.0))
    assert y[OUT["saturated"]] == 1.0
    assert_allclose(y[OUT["T_act"]], T_max, rtol=1e-14)
    assert_allclose([y[OUT[f"w{i}"]] for i in range(1, 5)], [p.w_max] * 4, rtol=1e-15)
    y = law.step(1e-3, 1e-3, (p.m * p.g, 0.0, 0.0, 0.0))
    assert y[OUT["saturated"]] == 0.0


# -- motor lag ---------------------------------------------------------------


def test_motor_lag_hover_and_response():
    p = PlantParams(tau_motor=0.02, Dx=0.0, Dy=0.0, Dz=0.0, **QUIET)
    law = QuadrotorPlantLaw(p)
    y0 = law.initial_outputs(0.0)
    assert_allclose(y0[OUT["w1"]], p.hover_speed, rtol=1e-15)
    rows = run(law, 1000, (p.m * p.g, 0.0, 0.0, 0.0))
    assert_allclose(rows[-1][OUT["z"]], p.z0, rtol=0, atol=1e-9)
    # a thrust step: the rotor speeds approach the command as 1 - exp(-t/tau)
    T1 = 1.2 * p.m * p.g
    rows = run(law, 200, (T1, 0.0, 0.0, 0.0), t0=1.0)
    T_act = np.array([r[OUT["T_act"]] for r in rows])
    assert np.all(np.diff(T_act) > 0)
    assert p.m * p.g < T_act[0] < T1
    assert_allclose(T_act[-1], T1, rtol=1e-3)
    w_cmd = math.sqrt(T1 / (4 * p.b))
    w_end = w_cmd + (p.hover_speed - w_cmd) * math.exp(-0.2 / p.tau_motor)
    assert_allclose(law.get_state()["wr"], [w_end] * 4, rtol=1e-12)
    # T_act is the step's mean thrust: level, no drag, vz = integral of (T/m - g)
    assert_allclose(rows[-1][OUT["vz"]], np.sum(T_act / p.m - p.g) * 1e-3, rtol=1e-9)


def test_motor_lag_mean_matches_fine_sampling():
    """*_act with motor lag is the time average of the applied thrust and torques."""
    p = PlantParams(tau_motor=0.05)
    law = QuadrotorPlantLaw(p)
    cmd = (18.0, 0.02, -0.01, 0.004)
    y = law.step(0.0, 0.01, cmd)
    w2c, *_ = allocate(*cmd, p)
    c = np.sqrt(w2c)
    d = p.hover_speed - c
    tt = np.linspace(0, 0.01, 20001)
    w2 = (c[:, None] + d[:, None] * np.exp(-tt / p.tau_motor)) ** 2
    mean = trapezoid(np.array(allocation_matrix(p)) @ w2, tt, axis=1) / 0.01
    assert_allclose(
        [y[OUT[n]] for n in ("T_act", "Mx_act", "My_act", "Mz_act")],
        mean,
        rtol=1e-8,
        atol=1e-12,
    )


# -- state and noise ---------------------------------------------------------


def inputs(k):
    return (15.0 + 0.5 * math.sin(0.01 * k), 0.002 * math.cos(0.02 * k), -0.001, 0.0005)


@pytest.mark.parametrize("tau_motor", [0.0, 0.03])
def test_get_set_state_continues_bit_identically(tau_motor):
    p = PlantParams(noise_std=0.005, noise_std_rate=0.01, seed=7, tau_motor=tau_motor)
    law = QuadrotorPlantLaw(p)
    law.initial_outputs(0.0)
    h = 1e-3
    for k in range(50):
        law.step(k * h, h, inputs(k))
    snap = json.loads(json.dumps(law.get_state()))  # JSON-serialisable
    first = [law.step(k * h, h, inputs(k)) for k in range(50, 100)]
    # restore into the same law and into a fresh one
    law.set_state(snap)
    again = [law.step(k * h, h, inputs(k)) for k in range(50, 100)]
    fresh = QuadrotorPlantLaw(p)
    fresh.set_state(snap)
    third = [fresh.step(k * h, h, inputs(k)) for k in range(50, 100)]
    assert first == again == third
    # the noise really is on
    y = first[-1]
    assert y[OUT["phi_m"]] != y[OUT["phi"]] and y[OUT["r_m"]] != y[OUT["r"]]


def test_same_seed_same_noise():
    p = PlantParams(noise_std=0.005, noise_std_rate=0.002, seed=42)
    a, b = QuadrotorPlantLaw(p), QuadrotorPlantLaw(p)
    c = QuadrotorPlantLaw(dataclasses.replace(p, seed=43))
    ya, yb, yc = a.initial_outputs(0.0), b.initial_outputs(0.0), c.initial_outputs(0.0)
    assert ya == yb and ya != yc
    ra = [a.step(k * 1e-3, 1e-3, inputs(k)) for k in range(200)]
    rb = [b.step(k * 1e-3, 1e-3, inputs(k)) for k in range(200)]
    assert ra == rb
    # noise statistics: attitude std noise_std, rates std noise_std_rate, mean 0
    att = np.array([[r[OUT[n + "_m"]] - r[OUT[n]] for n in ("phi", "theta", "psi")] for r in ra])
    rat = np.array([[r[OUT[n + "_m"]] - r[OUT[n]] for n in ("p", "q", "r")] for r in ra])
    assert_allclose(att.std(), 0.005, rtol=0.1)
    assert_allclose(rat.std(), 0.002, rtol=0.1)
    assert abs(att.mean()) < 3 * 0.005 / math.sqrt(att.size)


def test_noise_off_measured_equals_true():
    law = QuadrotorPlantLaw(PlantParams())
    for y in [law.initial_outputs(0.0), law.step(0.0, 1e-3, inputs(0))]:
        for n in ("phi", "theta", "psi", "p", "q", "r"):
            assert y[OUT[n + "_m"]] == y[OUT[n]]


# -- validation and failures ---------------------------------------------------


@pytest.mark.parametrize(
    "name, value",
    [
        ("m", -1.0),
        ("Jx", 0.0),
        ("b", float("nan")),
        ("w_max", float("inf")),
        ("Dz", -0.1),
        ("tau_motor", -0.01),
        ("noise_std", -1e-3),
        ("n_substeps", -1),
        ("n_substeps", 1.5),
        ("seed", -3),
        ("seed", 2**31),
        ("theta0", 1.5),
        ("z0", 2e3),
        ("d1_phase", float("nan")),
        ("m", "1.5"),
    ],
)
def test_bad_parameter_raises_naming_it(name, value):
    with pytest.raises(ValueError, match=rf"parameter {name}=") as e:
        PlantParams(**{name: value})
    assert repr(value) in str(e.value) or str(value) in str(e.value)
    assert "invalid" in str(e.value)


def test_bad_parameter_message_format():
    with pytest.raises(ValueError) as e:
        PlantParams(m=-1.0)
    assert str(e.value) == "parameter m=-1.0 is invalid: it must be finite and > 0"


def test_integer_like_parameters_are_coerced():
    p = PlantParams(m=2, n_substeps=np.int32(3), seed=np.int64(5))
    assert isinstance(p.m, float) and p.m == 2.0
    assert type(p.n_substeps) is int and type(p.seed) is int


def test_exploding_pitch_raises_step_error():
    p = PlantParams(theta0=1.3, **{k: v for k, v in QUIET.items() if k != "theta0"})
    law = QuadrotorPlantLaw(p)
    law.initial_outputs(0.0)
    before = law.get_state()
    with pytest.raises(StepError, match=r"theta=.* at t=") as e:
        run(law, 1000, (p.m * p.g, 0.0, 2.0, 0.0))
    assert "1.4" in str(e.value)
    # a failing step leaves the state of its start
    assert law.get_state()["s"] != before["s"]  # some steps succeeded first
    st = law.get_state()
    with pytest.raises(StepError):
        law.step(10.0, 1e-3, (p.m * p.g, 0.0, 2.0, 0.0))
    assert law.get_state() == st


def test_non_finite_state_raises_step_error():
    law = QuadrotorPlantLaw(PlantParams())
    with pytest.raises(StepError, match=r"state \w+=nan is not finite at t="):
        law.step(0.0, 1e-3, (float("nan"), 0.0, 0.0, 0.0))


def test_far_position_raises_step_error():
    law = QuadrotorPlantLaw(PlantParams(x0=999.99, u0=100.0, **QUIET))
    with pytest.raises(StepError, match=r"state x=1000.* m left \|x\| <= 1000 m at t="):
        run(law, 10, (14.715, 0.0, 0.0, 0.0))


def test_bad_step_size_raises_step_error():
    law = QuadrotorPlantLaw(PlantParams())
    with pytest.raises(StepError, match="step size"):
        law.step(0.0, 0.0, (14.715, 0.0, 0.0, 0.0))


# -- the FMU script's declarations ----------------------------------------------


def test_fmu_declarations_match_law():
    assert tuple(v.name for v in QuadrotorPlant.OUTPUTS) == QuadrotorPlantLaw.OUTPUTS
    assert tuple(v.name for v in QuadrotorPlant.INPUTS) == QuadrotorPlantLaw.INPUTS
    defaults = PlantParams()
    names = [f.name for f in dataclasses.fields(PlantParams)]
    assert [v.name for v in QuadrotorPlant.PARAMETERS] == names
    for v in QuadrotorPlant.PARAMETERS:
        assert v.start == getattr(defaults, v.name), v.name
        assert v.type == ("Integer" if v.name in ("n_substeps", "seed") else "Real"), v.name
        assert v.unit and v.description, v.name
    interval = {v.name for v in QuadrotorPlant.OUTPUTS if v.interval}
    assert interval == {
        "w1", "w2", "w3", "w4", "T_act", "Mx_act", "My_act", "Mz_act", "saturated"
    }  # fmt: skip
    for v in (*QuadrotorPlant.INPUTS, *QuadrotorPlant.OUTPUTS):
        assert v.unit and v.description, v.name
    # declared start values of the outputs are the default initial outputs
    y0 = QuadrotorPlantLaw(defaults).initial_outputs(0.0)
    assert_allclose([v.start for v in QuadrotorPlant.OUTPUTS], y0, rtol=1e-14, atol=0)


def test_law_contract_output_lengths():
    law = QuadrotorPlantLaw(PlantParams())
    assert len(law.initial_outputs(0.0)) == len(QuadrotorPlantLaw.OUTPUTS)
    assert len(law.step(0.0, 1e-3, (14.715, 0, 0, 0))) == len(QuadrotorPlantLaw.OUTPUTS)

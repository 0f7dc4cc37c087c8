"""Baseline controllers' pure laws: position PID, backstepping, SMC and the attitude PID.

Pure Python (no FMU is built or loaded): commands on hand-computed inputs, anti-windup,
initial outputs, state round trips, parameter checks, the FMU scripts' declarations, the
default gains read from ``baseline_gains.json``, and closed-loop sanity on a point mass
(position) and a rigid body (attitude). Tests that need particular gains pass them
explicitly (the hand-picked placeholders); the closed-loop ones fly the defaults.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu.attitude_pid import AttitudePID
from controller_fmu.laws import backstepping, common, pid, smc
from controller_fmu.laws.common import ATTITUDE_INPUTS, POSITION_INPUTS
from controller_fmu.position_bs import PositionBS
from controller_fmu.position_pid import PositionPID
from controller_fmu.position_smc import PositionSMC
from orchestrator.study.tune_baselines import PLACEHOLDERS

G = 9.81
M_NOM = 1.5
H = 1e-3

POSITION_MAKERS = {
    "pid": pid.make_position_law,
    "bs": backstepping.make_law,
    "smc": smc.make_law,
}


def pos_inputs(ref=(0.0,) * 12, pos=(0.0,) * 3, vel=(0.0,) * 3):
    """Position-controller input vector in POSITION_INPUTS order."""
    u = [*ref, *pos, *vel]
    assert len(u) == len(POSITION_INPUTS)
    return u


def expected_command(a, psid, m_nom=M_NOM, g=G, tilt_max=0.5):
    """The extraction of docs/controllers.md (Thrust and angle extraction), written out
    independently of the code under test."""
    u1 = np.array([m_nom * a[0], m_nom * a[1], m_nom * (a[2] + g)])
    T = max(np.linalg.norm(u1), 0.1 * m_nom * g)
    s, c = math.sin(psid), math.cos(psid)
    phid = math.asin(np.clip((u1[0] * s - u1[1] * c) / T, -1, 1))
    thetad = math.atan2(u1[0] * c + u1[1] * s, u1[2])
    return (T, np.clip(phid, -tilt_max, tilt_max), np.clip(thetad, -tilt_max, tilt_max))


# a reference/state pair used by several command tests
REF = (1.0, -0.5, 2.0, 0.1, 0.2, -0.3, 0.05, -0.02, 0.4, 0.3, 0.0, 0.0)
POS = (0.9, -0.45, 2.2)
VEL = (0.0, 0.25, -0.1)
E = np.subtract(REF[0:3], POS)  # [0.1, -0.05, -0.2]
DE = np.subtract(REF[3:6], VEL)  # [0.1, -0.05, -0.2]
ACC_D = np.array(REF[6:9])


# --------------------------------------------------------------------------- commands


def test_pid_command_and_integrator_hand_computed():
    law = pid.make_position_law(
        dict(kp_x=1.0, kp_y=2.0, kp_z=3.0, kd_x=0.5, kd_y=1.0, kd_z=1.5, ki_x=2.0, ki_y=4.0,
             ki_z=6.0, i_max_x=1.0, i_max_y=1.0, i_max_z=1.0)
    )  # fmt: skip
    u = pos_inputs(REF, POS, VEL)
    # step 1: integral term still 0
    a1 = ACC_D + np.array([1.0, 2.0, 3.0]) * E + np.array([0.5, 1.0, 1.5]) * DE
    assert_allclose(a1, [0.2, -0.17, -0.5], rtol=0, atol=1e-12)
    assert_allclose(law.step(0.0, H, u), expected_command(a1, 0.3), rtol=1e-12, atol=1e-12)
    # the integrator advanced over h with the error at t: q = h*ki*e
    q = H * np.array([2.0, 4.0, 6.0]) * E
    assert_allclose(law.get_state()["q"], q, rtol=1e-12, atol=1e-15)
    # step 2, same inputs: the integral term enters
    assert_allclose(law.step(H, H, u), expected_command(a1 + q, 0.3), rtol=1e-12, atol=1e-12)


def test_backstepping_command_is_the_derived_law():
    c1, c2 = np.array([1.0, 2.0, 3.0]), np.array([0.5, 1.5, 2.5])
    law = backstepping.make_law(dict(c1_x=1.0, c1_y=2.0, c1_z=3.0, c2_x=0.5, c2_y=1.5, c2_z=2.5))
    z1 = E
    alpha = np.array(REF[3:6]) + c1 * z1
    z2 = alpha - np.array(VEL)
    a = ACC_D + c1 * (np.array(REF[3:6]) - VEL) + z1 + c2 * z2
    out = law.step(0.0, H, pos_inputs(REF, POS, VEL))
    assert_allclose(out, expected_command(a, 0.3), rtol=1e-12, atol=1e-12)
    # equivalently a PD with kp = 1 + c1 c2, kd = c1 + c2
    assert_allclose(a, ACC_D + (1 + c1 * c2) * E + (c1 + c2) * DE, rtol=1e-12, atol=1e-12)


def test_smc_command_inside_and_outside_the_boundary_layer():
    p = dict(lam_x=2.0, lam_y=1.0, lam_z=3.0, k_x=1.5, k_y=2.0, k_z=4.0,
             phi_x=1.0, phi_y=0.01, phi_z=0.2)  # fmt: skip
    law = smc.make_law(p)
    lam = np.array([2.0, 1.0, 3.0])
    s = DE + lam * E  # [0.3, -0.1, -0.8]
    assert_allclose(s, [0.3, -0.1, -0.8], rtol=0, atol=1e-12)
    # x inside its layer (0.3 / 1.0), y and z outside (saturated at -1)
    sat = np.array([0.3, -1.0, -1.0])
    a = ACC_D + lam * DE + np.array([1.5, 2.0, 4.0]) * sat
    out = law.step(0.0, H, pos_inputs(REF, POS, VEL))
    assert_allclose(out, expected_command(a, 0.3), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", sorted(POSITION_MAKERS))
def test_position_law_at_rest_on_reference_hovers(name):
    law = POSITION_MAKERS[name]({})
    ref = (0.3, -0.2, 2.0, 0, 0, 0, 0, 0, 0, 0.7, 0, 0)
    out = law.step(0.0, H, pos_inputs(ref, (0.3, -0.2, 2.0)))
    assert_allclose(out, (M_NOM * G, 0.0, 0.0), rtol=1e-12, atol=1e-12)


def test_position_tilt_clip_keeps_thrust():
    law = backstepping.make_law({**PLACEHOLDERS["bs"], "tilt_max": 0.2})
    out = law.step(0.0, H, pos_inputs(pos=(-5.0, 0.0, 0.0)))  # large +x error
    a = np.array([(1 + 2 * 2) * 5.0, 0.0, 0.0])
    T = M_NOM * math.hypot(a[0], G)
    assert_allclose(out, (T, 0.0, 0.2), rtol=1e-12, atol=1e-12)


def test_attitude_pid_hand_computed_two_steps():
    law = pid.make_attitude_law({})
    kp3 = np.array([7.5, 10.0, 3.8])
    kp4 = np.array([0.21, 0.14, 0.82])
    kd4 = np.array([0.01, 0.0, 0.0])
    ki4 = np.array([0.002, 0.002, 0.02])
    N = 100.0
    sp = np.array([0.1, -0.05, 0.2])
    att1, rate1 = np.array([0.02, 0.01, 0.15]), np.array([0.3, -0.2, 0.1])
    att2, rate2 = np.array([0.021, 0.009, 0.151]), np.array([0.31, -0.21, 0.12])
    u1 = [*sp, 0.05, 0.0, *att1, *rate1]
    u2 = [*sp, 0.05, 0.0, *att2, *rate2]
    e1 = kp3 * (sp - att1) - rate1
    e2 = kp3 * (sp - att2) - rate2
    # first step: derivative 0 (filter started at its first input), integral 0
    assert_allclose(law.step(0.0, H, u1), kp4 * e1, rtol=1e-12, atol=1e-15)
    # second step: filter state still e1 (it was at rest), integral h*e1
    m2 = kp4 * e2 + kd4 * N * (e2 - e1) + ki4 * H * e1
    assert_allclose(law.step(H, H, u2), m2, rtol=1e-12, atol=1e-15)


def test_attitude_pid_backward_difference_and_feedforward():
    law = pid.make_attitude_law({"deriv_N": 0.0, "kd4_q": 0.02, "rate_ff": 1})
    kp3 = np.array([7.5, 10.0, 3.8])
    kp4 = np.array([0.21, 0.14, 0.82])
    kd4 = np.array([0.01, 0.02, 0.0])
    ki4 = np.array([0.002, 0.002, 0.02])
    sp, dpsid = np.array([0.1, -0.05, 0.2]), 0.4
    att1, rate1 = np.array([0.2, -0.3, 0.15]), np.array([0.3, -0.2, 0.1])
    att2, rate2 = np.array([0.21, -0.29, 0.16]), np.array([0.25, -0.1, 0.2])

    def err(att, rate):
        phi, th = att[0], att[1]
        ff = dpsid * np.array(
            [-math.sin(th), math.sin(phi) * math.cos(th), math.cos(phi) * math.cos(th)]
        )
        return kp3 * (sp - att) + ff - rate

    e1, e2 = err(att1, rate1), err(att2, rate2)
    law.step(0.0, H, [*sp, dpsid, 0.0, *att1, *rate1])
    out = law.step(H, H, [*sp, dpsid, 0.0, *att2, *rate2])
    assert_allclose(out, kp4 * e2 + kd4 * (e2 - e1) / H + ki4 * H * e1, rtol=1e-10, atol=1e-12)


def test_attitude_pid_wraps_the_yaw_error():
    law = pid.make_attitude_law({})
    out = law.step(0.0, H, [0, 0, math.pi - 0.1, 0, 0, 0, 0, -math.pi + 0.1, 0, 0, 0])
    assert_allclose(out, (0.0, 0.0, 0.82 * 3.8 * -0.2), rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- anti-windup


def test_pid_integrator_is_clamped():
    law = pid.make_position_law(
        {**PLACEHOLDERS["pid"], "i_max_x": 0.5, "i_max_y": 0.3, "i_max_z": 0.7})
    u = pos_inputs(pos=(-0.02, 0.02, -0.02))  # small errors: no saturation
    for k in range(5000):
        law.step(k * H, H, u)
    assert_allclose(law.get_state()["q"], [0.5, -0.3, 0.7], rtol=0, atol=0)


def test_pid_conditional_integration_freezes_into_tilt_saturation():
    law = pid.make_position_law({**PLACEHOLDERS["pid"], "tilt_max": 0.05, "ki_y": 0.0})
    u = pos_inputs(pos=(-1.0, 0.0, 0.0))  # ax = 12 m/s2: theta clipped at 0.05
    _, _, thetad = law.step(0.0, H, u)
    assert thetad == 0.05
    assert law.get_state()["q"] == [0.0, 0.0, 0.0]
    # still saturated, but the error now unwinds the integrator: it integrates
    law.set_state({"q": [1.9, 0.0, 0.0]})
    u = pos_inputs(pos=(0.01, 0.0, 0.0), vel=(-0.5, 0.0, 0.0))  # ex < 0, ax > 0
    _, _, thetad = law.step(0.0, H, u)
    assert thetad == 0.05
    assert_allclose(law.get_state()["q"], [1.9 - H * 8.0 * 0.01, 0.0, 0.0], rtol=1e-12, atol=0)


def test_pid_conditional_integration_freezes_at_minimum_thrust():
    law = pid.make_position_law({**PLACEHOLDERS["pid"], "kp_z": 1.0})
    T, _, _ = law.step(0.0, H, pos_inputs(pos=(0.0, 0.0, 9.5)))  # az = -9.5: T at T_min
    assert_allclose(T, 0.1 * M_NOM * G, rtol=1e-12, atol=0)
    assert law.get_state()["q"] == [0.0, 0.0, 0.0]


# --------------------------------------------------------------------------- contract


LAWS = {
    "pid": (pid.make_position_law, POSITION_INPUTS, (M_NOM * G, 0.0, 0.0)),
    "bs": (backstepping.make_law, POSITION_INPUTS, (M_NOM * G, 0.0, 0.0)),
    "smc": (smc.make_law, POSITION_INPUTS, (M_NOM * G, 0.0, 0.0)),
    "att": (pid.make_attitude_law, ATTITUDE_INPUTS, (0.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("name", sorted(LAWS))
def test_initial_outputs(name):
    make, _, expected = LAWS[name]
    assert_allclose(make({}).initial_outputs(0.0), expected, rtol=0, atol=0)
    assert_allclose(make({"m_nom": 2.0} if name != "att" else {}).initial_outputs(3.0),
                    (2.0 * G, 0, 0) if name != "att" else expected, rtol=0, atol=0)  # fmt: skip


@pytest.mark.parametrize("name", sorted(LAWS))
def test_state_round_trip_continues_bit_identically(name):
    make, inputs, _ = LAWS[name]
    rng = np.random.default_rng(7)
    us = [list(rng.uniform(-0.3, 0.3, len(inputs))) for _ in range(60)]
    a = make({})
    for k in range(30):
        a.step(k * H, H, us[k])
    saved = json.loads(json.dumps(a.get_state()))
    tail_a = [a.step(k * H, H, us[k]) for k in range(30, 60)]
    b = make({})
    b.set_state(saved)
    tail_b = [b.step(k * H, H, us[k]) for k in range(30, 60)]
    assert tail_a == tail_b


@pytest.mark.parametrize(
    "make, params, match",
    [
        (pid.make_position_law, {"kp_x": -1.0}, r"kp_x=-1\.0 .*> 0"),
        (pid.make_position_law, {"kd_z": 0.0}, r"kd_z=0\.0 .*> 0"),
        (pid.make_position_law, {"ki_y": -0.1}, r"ki_y=-0\.1 .*>= 0"),
        (pid.make_position_law, {"i_max_x": math.inf}, r"i_max_x=inf .*finite"),
        (pid.make_position_law, {"m_nom": 0.0}, r"m_nom=0\.0 .*> 0"),
        (pid.make_position_law, {"tilt_max": 1.6}, r"tilt_max=1\.6 .*< pi/2"),
        (pid.make_position_law, {"kq_x": 1.0}, r"unknown parameter.*kq_x"),
        (backstepping.make_law, {"c1_y": -2.0}, r"c1_y=-2\.0 .*> 0"),
        (backstepping.make_law, {"g": math.nan}, r"g=nan .*finite"),
        (smc.make_law, {"phi_z": 0.0}, r"phi_z=0\.0 .*> 0"),
        (smc.make_law, {"k_x": -1.0}, r"k_x=-1\.0 .*>= 0"),
        (smc.make_law, {"lam_y": 0.0}, r"lam_y=0\.0 .*> 0"),
        (pid.make_attitude_law, {"kp3_theta": 0.0}, r"kp3_theta=0\.0 .*> 0"),
        (pid.make_attitude_law, {"kd4_p": -0.01}, r"kd4_p=-0\.01 .*>= 0"),
        (pid.make_attitude_law, {"deriv_N": -1.0}, r"deriv_N=-1\.0 .*>= 0"),
        (pid.make_attitude_law, {"rate_ff": 2}, r"rate_ff=2 .*0 or 1"),
    ],
)
def test_bad_parameters_raise(make, params, match):
    with pytest.raises(ValueError, match=match):
        make(params)


def test_attitude_derivative_filter_refuses_a_too_long_step():
    law = pid.make_attitude_law({"deriv_N": 100.0})
    with pytest.raises(ValueError, match=r"deriv_N=100\.0 .*h=0\.03.*< 2"):
        law.step(0.0, 0.03, [0.0] * len(ATTITUDE_INPUTS))


SCRIPTS = {
    PositionPID: (pid.make_position_law, pid.PositionPIDParams),
    PositionBS: (backstepping.make_law, backstepping.PositionBSParams),
    PositionSMC: (smc.make_law, smc.PositionSMCParams),
    AttitudePID: (pid.make_attitude_law, pid.AttitudePIDParams),
}


@pytest.mark.parametrize("cls", list(SCRIPTS), ids=lambda c: c.__name__)
def test_fmu_declarations_match_the_law(cls):
    make, params_cls = SCRIPTS[cls]
    declared = {v.name: v.start for v in cls.PARAMETERS}
    law = make(declared)  # every declared parameter is accepted, defaults as declared
    assert tuple(v.name for v in cls.INPUTS) == law.INPUTS
    assert tuple(v.name for v in cls.OUTPUTS) == law.OUTPUTS
    assert sorted(declared) == sorted(f.name for f in fields(params_cls))  # gains first
    assert declared == {f.name: f.default for f in fields(params_cls)}
    assert all(v.interval for v in cls.OUTPUTS)
    for v in (*cls.INPUTS, *cls.OUTPUTS, *cls.PARAMETERS):
        assert v.unit and v.description, v.name
    assert cls.DESCRIPTION


# --------------------------------------------------------------------------- default gains

PARAM_CLASSES = {"pid": pid.PositionPIDParams, "bs": backstepping.PositionBSParams,
                 "smc": smc.PositionSMCParams}


@pytest.mark.parametrize("law", sorted(PARAM_CLASSES))
def test_default_gains_are_the_committed_file(law):
    data = json.loads(common.BASELINE_GAINS_PATH.read_text(encoding="utf-8"))
    gains = data["gains"][law]
    defaults = {f.name: f.default for f in fields(PARAM_CLASSES[law])}
    assert set(gains) == set(PLACEHOLDERS[law])  # the file holds every gain, nothing else
    assert {k: defaults[k] for k in gains} == gains
    assert (defaults["m_nom"], defaults["g"], defaults["tilt_max"]) == (1.5, 9.81, 0.5)


def test_gains_file_is_never_a_detuning():
    """The committed file records its tuning: no baseline scored worse than its placeholders."""
    data = json.loads(common.BASELINE_GAINS_PATH.read_text(encoding="utf-8"))
    for law, s in data.get("tuning", {}).items():
        if s["choice"] == "tuned":
            assert s["J_tuned"] < s["J_placeholder"], law
            assert s["J_tuned_2x"] <= s["J_placeholder_2x"], law
        else:
            assert data["gains"][law] == PLACEHOLDERS[law], law


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["gains"].pop("bs"), r"no gains for the position baseline 'bs'"),
        (lambda d: d["gains"]["bs"].pop("c2_z"), r"missing: c2_z"),
        (lambda d: d["gains"]["bs"].update(c3_x=1.0), r"unknown: c3_x"),
        (lambda d: d["gains"]["bs"].update(c1_x="2"), r"bs\.c1_x='2' is not a finite number"),
        (lambda d: d["gains"]["bs"].update(c1_x=True), r"bs\.c1_x=True is not a finite"),
    ],
)
def test_gains_file_errors_name_the_problem(tmp_path, edit, match):
    data = json.loads(common.BASELINE_GAINS_PATH.read_text(encoding="utf-8"))
    edit(data)
    p = tmp_path / "gains.json"
    p.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=match):
        common.load_baseline_gains("bs", backstepping.GAIN_FIELDS, p)


def test_gains_file_rejects_non_finite(tmp_path):
    data = json.loads(common.BASELINE_GAINS_PATH.read_text(encoding="utf-8"))
    data["gains"]["smc"]["k_z"] = float("inf")
    p = tmp_path / "gains.json"
    p.write_text(json.dumps(data))  # JSON 'Infinity'
    with pytest.raises(ValueError, match=r"smc\.k_z=inf is not a finite number"):
        common.load_baseline_gains("smc", smc.GAIN_FIELDS, p)
    assert common.load_baseline_gains("pid", pid.GAIN_FIELDS, p) == {
        k: float(v) for k, v in data["gains"]["pid"].items()}


def test_position_ports_are_the_spec_ports():
    assert POSITION_INPUTS == (
        "xd", "yd", "zd", "vxd", "vyd", "vzd", "axd", "ayd", "azd", "psid", "dpsid", "ddpsid",
        "x", "y", "z", "vx", "vy", "vz",
    )  # fmt: skip
    assert ATTITUDE_INPUTS == (
        "phid", "thetad", "psid", "dpsid", "ddpsid", "phi", "theta", "psi", "p", "q", "r",
    )  # fmt: skip


# --------------------------------------------------------------------------- closed loop


def rot(phi, theta, psi):
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def fly_point_mass(law, target, psid, m, t_end, h=2e-3):
    """ẍ = R(φd, θd, ψd)·[0, 0, T]/m − [0, 0, g]: the commanded attitude taken at once."""
    p = np.array([0.0, 0.0, 1.0])
    v = np.zeros(3)
    ref = (*target, 0, 0, 0, 0, 0, 0, psid, 0, 0)
    err = []
    for k in range(int(round(t_end / h))):
        T, phid, thetad = law.step(k * h, h, [*ref, *p, *v])
        acc = rot(phid, thetad, psid)[:, 2] * T / m - np.array([0.0, 0.0, G])
        v = v + h * acc  # semi-implicit Euler
        p = p + h * v
        err.append(np.linalg.norm(np.subtract(target, p)))
    return np.array(err), v


@pytest.mark.parametrize("name", sorted(POSITION_MAKERS))
def test_position_law_flies_to_a_hover_point_1m_away(name):
    target = np.array([0.0, 0.0, 1.0]) + np.array([0.6, -0.48, 0.64])  # 1 m away
    assert_allclose(np.linalg.norm(target - [0, 0, 1]), 1.0, rtol=1e-12)
    err, v = fly_point_mass(POSITION_MAKERS[name]({}), target, 0.4, M_NOM, 8.0)
    assert err.max() < 1.3  # overshoot below 0.3 m
    assert err[int(5.0 / 2e-3) :].max() < 0.01  # settled within 1 cm by 5 s
    assert_allclose(err[-1], 0.0, rtol=0, atol=2e-3)
    assert_allclose(v, 0.0, rtol=0, atol=5e-3)


def test_position_pid_integral_removes_a_mass_error():
    target = (0.6, -0.48, 1.64)
    law = pid.make_position_law({})
    err, _ = fly_point_mass(law, target, 0.0, 1.2 * M_NOM, 10.0)  # 20 % heavier
    assert_allclose(err[-1], 0.0, rtol=0, atol=1e-3)
    # the z integral term carries g·(m/m_nom − 1)
    assert_allclose(law.get_state()["q"][2], 0.2 * G, rtol=2e-3)
    bs = backstepping.PositionBSParams()
    bs_err, _ = fly_point_mass(backstepping.make_law({}), target, 0.0, 1.2 * M_NOM, 10.0)
    # the nominal-model BS keeps a steady z error (no integral): kp_z·e_z = g·(m/m_nom − 1)
    assert_allclose(bs_err[-1], 0.2 * G / (1 + bs.c1_z * bs.c2_z), rtol=0.02)


def fly_rigid_body(law, sp, dpsid, t_end, h=1e-3):
    """ṗ = Mx/Jx, q̇ = My/Jy, ṙ = Mz/Jz; small angles: (φ̇, θ̇, ψ̇) = (p, q, r)."""
    J = np.array([1.745e-2, 1.745e-2, 3.175e-2])
    att, rate = np.zeros(3), np.zeros(3)
    hist = []
    for k in range(int(round(t_end / h))):
        t = k * h
        psid = sp[2] + dpsid * t
        M = np.array(law.step(t, h, [sp[0], sp[1], psid, dpsid, 0.0, *att, *rate]))
        rate = rate + h * M / J
        att = att + h * rate
        hist.append(np.array([sp[0], sp[1], psid + dpsid * h]) - att)
    return np.array(hist)


def test_attitude_pid_tracks_a_small_step():
    sp = np.array([0.1, -0.08, 0.05])
    e = fly_rigid_body(pid.make_attitude_law({}), sp, 0.0, 3.0)
    assert np.all(np.abs(e).max(axis=0) <= np.abs(sp) * 1.25)  # overshoot < 25 %
    assert_allclose(e[int(2.0 / 1e-3) :], 0.0, rtol=0, atol=1e-3)


def test_attitude_pid_yaw_ramp_error_and_feedforward():
    # the paper's form keeps a yaw error psi_dot_d / kp3 on a ramp; feedforward removes it
    e0 = fly_rigid_body(pid.make_attitude_law({}), np.zeros(3), 0.2, 6.0)
    e1 = fly_rigid_body(pid.make_attitude_law({"rate_ff": 1}), np.zeros(3), 0.2, 6.0)
    assert_allclose(e0[-1, 2], 0.2 / 3.8, rtol=0.02)
    assert_allclose(e1[-1, 2], 0.0, rtol=0, atol=1e-4)


# --------------------------------------------------------------------------- tuning procedure


def test_tuning_grid_time_scales_the_placeholders():
    from orchestrator.study import tune_baselines as tb

    g = tb.scaled("pid", 2.0, 0.5)
    p = PLACEHOLDERS["pid"]
    assert g["kp_x"] == g["kp_y"] == 4 * p["kp_x"] and g["kd_x"] == 2 * p["kd_x"]
    assert g["ki_y"] == 8 * p["ki_y"]
    assert g["kp_z"] == p["kp_z"] / 4 and g["ki_z"] == p["ki_z"] / 8
    assert g["i_max_x"] == p["i_max_x"] and g["i_max_z"] == p["i_max_z"]  # not scaled
    # SMC: every pole scales with s (k/phi and lam both by s)
    s = tb.scaled("smc", 3.0, 1.0)
    q = PLACEHOLDERS["smc"]
    assert_allclose(s["k_x"] / s["phi_x"], 3 * q["k_x"] / q["phi_x"], rtol=1e-12)
    assert s["lam_y"] == 3 * q["lam_y"] and s["k_z"] == q["k_z"]
    assert tb.scaled("bs", 1.0, 1.0) == PLACEHOLDERS["bs"]


def test_tuning_knobs_tie_x_and_y_and_cover_every_gain():
    from orchestrator.study import tune_baselines as tb

    for law, knobs in tb.KNOBS.items():
        fields_ = [f for k in knobs for f in k.fields]
        assert sorted(fields_) == sorted(PLACEHOLDERS[law]), law
        for k in knobs:
            assert len(k.fields) == (2 if k.group == "xy" else 1)
    v = tb.knobs_of("bs", PLACEHOLDERS["bs"])
    assert tb.gains_from_knobs("bs", PLACEHOLDERS["bs"], v) == PLACEHOLDERS["bs"]


def test_tuning_score_and_options():
    from orchestrator.study import tune_baselines as tb

    rec = np.zeros(4, dtype=[(n, float) for n in tb.RECORD])
    rec["trajectory.xd"] = [0.3, 0.0, 0.0, 0.0]  # rms 0.15
    rec["plant.z"] = [0.0, 0.4, 0.0, 0.0]  # rms 0.2
    s = tb.score(rec)
    assert_allclose([s["rms_ex"], s["rms_ey"], s["rms_ez"], s["J"]], [0.15, 0.0, 0.2, 0.25])
    with pytest.raises(ValueError, match="include 1.0"):
        tb.TuneOptions(out="x", grid=(0.5, 2.0))
    with pytest.raises(ValueError, match="unknown baseline"):
        tb.TuneOptions(out="x", laws=("lqr",))


def test_gains_file_text_is_deterministic_and_loadable(tmp_path):
    from orchestrator.study import tune_baselines as tb

    opts = tb.TuneOptions(out=str(tmp_path))
    summary = {"bs": {"choice": "tuned", "J_placeholder": 0.2, "J_tuned": 0.1}}
    a = tb.gains_file_text(PLACEHOLDERS, summary, opts)
    assert a == tb.gains_file_text(dict(PLACEHOLDERS), dict(summary), opts)
    p = tmp_path / "g.json"
    p.write_text(a)
    assert common.load_baseline_gains("smc", smc.GAIN_FIELDS, p) == PLACEHOLDERS["smc"]
    assert json.loads(a)["tuning"] == summary

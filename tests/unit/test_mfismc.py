"""MFISMC attitude law, eq. (33), and its tracking differentiator (docs/controllers.md,
MFISMC attitude controller; docs/timing.md, Step semantics; docs/ports.md)."""

from __future__ import annotations

import json
import math
from dataclasses import fields

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu.attitude_mfismc import AttitudeMFISMC
from controller_fmu.laws.mfismc import (
    DEFAULTS_PATH,
    MFISMCLaw,
    MFISMCParams,
    load_defaults,
    make_law,
)
from controller_fmu.laws.td import TD2
from fmu_base.slave import StepError

JX, JY, JZ = 1.745e-2, 1.745e-2, 3.175e-2
G_DIAG = (1 / JX, 0.0, 0.0, 0.0, 1 / JY, 0.0, 0.0, 0.0, 1 / JZ)


# -- defaults file -----------------------------------------------------------------------
def test_defaults_file_is_an_identified_model_near_the_physics_prior():
    """The shipped F1, G come from Algorithm 1 (quadfmu identify --update-defaults): G near
    diag(1/J) (within 1 % on the diagonal, off-diagonal below 1 % of it), well conditioned."""
    d = load_defaults()
    F1, G = np.array(d["F1"]), np.array(d["G"])
    assert F1.shape == (3, 6) and G.shape == (3, 3)
    assert_allclose(np.diag(G), np.diag(np.reshape(G_DIAG, (3, 3))), rtol=1e-2, atol=0)
    off = np.abs(G - np.diag(np.diag(G))).max(axis=1) / np.abs(np.diag(G))
    assert (off < 1e-2).all()
    assert np.isfinite(F1).all() and np.linalg.cond(G) < 10
    assert d["source"]
    p = MFISMCParams()
    assert p.F1 == tuple(np.ravel(d["F1"])) and p.G == tuple(np.ravel(d["G"]))
    assert DEFAULTS_PATH.name == "mfismc_defaults.json"


def test_defaults_file_with_a_wrong_shape_is_refused(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"F1": [[0.0] * 6] * 3, "G": [[1.0, 0.0], [0.0, 1.0]]}))
    with pytest.raises(ValueError, match="G must be a 3 x 3"):
        load_defaults(f)


# -- eq. (33) ----------------------------------------------------------------------------
def test_torque_hand_computed_with_the_physics_prior():
    """F1 = 0, G = diag(1/J); first step: the differentiator sits at its input at rest."""
    law = MFISMCLaw(MFISMCParams(F1=(0.0,) * 18, G=G_DIAG))
    u = [0.2, -0.1, 0.3, 0.05, -0.02, 0.1, 0.6, 0.25, 0.3, -0.2, 0.1]
    Mx, My, Mz, phf, thf, dphf, dthf = law.step(0.0, 1e-3, u)
    assert (phf, thf, dphf, dthf) == (0.2, -0.1, 0.0, 0.0)
    # phi: e = 0.1, de = -0.3, s = 5*0.1 - 0.3 = 0.2, H = 1
    v_phi = 0.0 + 5 * (-0.3) + 5 * math.tanh(10 * 0.2) + 1
    # theta: e = -0.7 (beyond E3_max: sat = -0.5, H = 0), de = 0.2, s = -2.5 + 0.2
    v_theta = 0.0 + 0.0 + 5 * math.tanh(9 * -2.3) - 1
    # psi: e = 0.05, de = 0.05 - 0.1, s = 0.25 - 0.05 = 0.2, H = 1, dd = -0.02
    v_psi = -0.02 + 5 * (-0.05) + 5 * math.tanh(10 * 0.2) + 1
    assert_allclose([Mx, My, Mz], [JX * v_phi, JY * v_theta, JZ * v_psi], rtol=1e-13, atol=0)
    assert law.initial_outputs(0.0) == (0.0,) * 7


def test_general_f1_and_g_against_numpy():
    rng = np.random.default_rng(3)
    F1 = rng.uniform(-1, 1, (3, 6))
    G = np.diag([50.0, 60.0, 30.0]) + rng.uniform(-5, 5, (3, 3))
    p = MFISMCParams(F1=tuple(F1.ravel()), G=tuple(G.ravel()), k2_theta=7.0, tau_psi=3.0)
    law = MFISMCLaw(p)
    tau, k1, k2, k3 = np.array([5, 5, 3.0]), np.array([5, 5, 5.0]), np.array([10, 7, 10.0]), 1.0
    r = 40.0
    x, dx = None, np.zeros(2)  # an independent differentiator for phid, thetad
    h = 1e-3
    for k in range(300):
        t = k * h
        u = [0.1 * math.sin(3 * t), 0.05 + 0.2 * (t > 0.1), 0.2 * t, 0.2, 0.0]
        u += rng.uniform(-0.3, 0.3, 6).tolist()
        out = law.step(t, h, u)
        vin = np.array(u[:2])
        if x is None:
            x = vin.copy()
        ddx = -(r**2) * (x - vin) - 2 * r * dx
        x3d, dx3d, ddx3d = np.r_[x, u[2]], np.r_[dx, u[3]], np.r_[ddx, u[4]]
        xl = np.array(u[5:])
        e, de = x3d - xl[:3], dx3d - xl[3:]
        s = tau * np.clip(e, -0.5, 0.5) + de
        H = (np.abs(e) < 0.5).astype(float)
        v = ddx3d - F1 @ xl + tau * H * de + k1 * np.tanh(k2 * s) + k3 * np.sign(s)
        assert_allclose(out[:3], np.linalg.solve(G, v), rtol=1e-9, atol=1e-12)
        assert_allclose(out[3:], np.r_[x, dx], rtol=1e-12, atol=1e-14)
        x, dx = x + h * dx, dx + h * ddx


@pytest.mark.parametrize(
    ("G", "match"),
    [
        ((1.0, 0, 0, 0, 1.0, 0, 0, 0, 1e-7), r"G=.*condition number 1e\+07 exceeds 1e\+06"),
        ((1.0, 2.0, 0, 2.0, 4.0, 0, 0, 0, 1.0), r"G=.*condition number (inf|[0-9.e+]+) exceeds"),
        ((0.0,) * 9, r"G=.*condition number"),
        ((1.0, 0, 0, 0, float("nan"), 0, 0, 0, 1.0), r"G=.*finite"),
        ((1.0,) * 8, r"G=.*9 numbers"),
    ],
)
def test_bad_g_is_refused(G, match):
    with pytest.raises(ValueError, match=match):
        MFISMCParams(G=G)


def test_g_just_inside_the_bound_is_kept_and_inverted():
    """Condition number 1/1.1e-6 ~ 9.1e5 <= 1e6: accepted as given, and G^-1 is exact."""
    from controller_fmu.laws.mfismc import COND_MAX, g_inverse

    G = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.1e-6)
    assert np.linalg.cond(np.reshape(G, (3, 3))) <= COND_MAX
    assert MFISMCParams(G=G).G == G
    assert_allclose(np.reshape(g_inverse(G), (3, 3)) @ np.reshape(G, (3, 3)), np.eye(3),
                    rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="condition number"):  # the same G a little worse
        MFISMCParams(G=(1.0, 0, 0, 0, 1.0, 0, 0, 0, 0.9e-6))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"tau_phi": 0.0}, r"tau_phi=0\.0 .*> 0"),
        ({"k1_psi": -1.0}, r"k1_psi=-1\.0 .*>= 0"),
        ({"k2_theta": -9.0}, r"k2_theta=-9\.0 .*> 0"),
        ({"E3_max": 0.0}, r"E3_max=0\.0 .*> 0"),
        ({"td_bandwidth": float("inf")}, r"td_bandwidth=inf .*finite"),
        ({"F1": (0.0,) * 17}, r"F1=.*18 numbers"),
    ],
)
def test_bad_parameters_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        MFISMCParams(**kw)


# -- tracking differentiator -------------------------------------------------------------
def test_td_starts_at_rest_and_converges_to_a_step():
    td = TD2(40.0)
    assert td.step(0.3, 1e-3) == (0.3, 0.0, 0.0)  # first input, at rest
    assert td.step(0.3, 1e-3) == (0.3, 0.0, 0.0)
    h, r = 1e-4, 40.0
    td = TD2(r)
    td.step(0.0, h)
    xs = {}
    for k in range(1, 10001):
        x, dx, ddx = td.step(1.0, h)
        xs[k] = (x, dx)
    # critically damped: x(t) = 1 - (1 + r t) exp(-r t), t from the step
    t = 500 * h
    assert_allclose(xs[501][0], 1 - (1 + r * t) * math.exp(-r * t), rtol=0, atol=2e-3)
    x, dx = xs[10000]
    assert_allclose([x, dx], [1.0, 0.0], rtol=0, atol=1e-9)
    assert max(v[0] for v in xs.values()) <= 1.0 + 1e-12  # no overshoot


def test_td_refuses_an_unstable_step():
    law = MFISMCLaw(MFISMCParams(td_bandwidth=40.0))
    with pytest.raises(StepError, match="h=0.05 s times td_bandwidth=40.0"):
        law.step(0.0, 0.05, [0.0] * 11)
    with pytest.raises(ValueError, match="td_bandwidth=-1"):
        TD2(-1.0)


# -- state, declarations -----------------------------------------------------------------
def test_state_round_trip_continues_bit_identically():
    law = MFISMCLaw(MFISMCParams())
    rng = np.random.default_rng(0)
    U = rng.uniform(-0.3, 0.3, (200, 11)).tolist()
    for k, u in enumerate(U[:100]):
        law.step(k * 1e-3, 1e-3, u)
    twin = MFISMCLaw(MFISMCParams())
    twin.set_state(json.loads(json.dumps(law.get_state())))
    for k, u in enumerate(U[100:], start=100):
        assert law.step(k * 1e-3, 1e-3, u) == twin.step(k * 1e-3, 1e-3, u)
    assert law.get_state() == twin.get_state()


def test_fmu_declarations_match_the_law():
    assert tuple(v.name for v in AttitudeMFISMC.INPUTS) == MFISMCLaw.INPUTS
    assert tuple(v.name for v in AttitudeMFISMC.OUTPUTS) == MFISMCLaw.OUTPUTS
    assert MFISMCLaw.OUTPUTS[:3] == ("Mx", "My", "Mz")
    assert all(v.interval for v in AttitudeMFISMC.OUTPUTS)
    decl = AttitudeMFISMC.INPUTS + AttitudeMFISMC.OUTPUTS + AttitudeMFISMC.PARAMETERS
    assert all(v.unit and v.description for v in decl)
    params = {v.name: v for v in AttitudeMFISMC.PARAMETERS}
    assert set(params) == {f.name for f in fields(MFISMCParams)}
    names = params["F1"].scalar_names()
    assert names[0] == "F1[1,1]" and names[5] == "F1[1,6]" and names[-1] == "F1[3,6]"
    assert params["G"].scalar_names()[-1] == "G[3,3]"
    law = make_law({n: v.start for n, v in params.items()})
    assert law.params == MFISMCParams()
    with pytest.raises(ValueError, match="unknown parameter.*k4_phi"):
        make_law({"k4_phi": 1.0})


# -- closed loop -------------------------------------------------------------------------
def test_closed_loop_rigid_body_tracks_a_roll_step_within_one_second():
    """Pure rigid body (dp/dt = Mx/Jx, ..., angle rates = body rates), explicit Euler."""
    law = MFISMCLaw(MFISMCParams())
    h = 1e-3
    x = [0.0] * 6  # phi theta psi p q r
    err = []
    for k in range(2000):
        t = k * h
        phid = 0.2 if t >= 0.1 else 0.0
        M = law.step(t, h, [phid, 0.0, 0.0, 0.0, 0.0, *x])[:3]
        x = [
            x[0] + h * x[3], x[1] + h * x[4], x[2] + h * x[5],
            x[3] + h * M[0] / JX, x[4] + h * M[1] / JY, x[5] + h * M[2] / JZ,
        ]  # fmt: skip
        err.append((t, x[0] - phid, x[1], x[2]))
    late = np.array([e[1:] for e in err if e[0] >= 1.1])
    assert np.abs(late).max() < 1e-4
    assert max(e[1] for e in err) < 0.2 * 0.01  # overshoot below 1 % of the step

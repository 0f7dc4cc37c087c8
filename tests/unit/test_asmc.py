"""Adaptive constrained SMC position law, pure Python (docs/controllers.md, Proposed
position controller; docs/timing.md, Step semantics; docs/ports.md)."""

from __future__ import annotations

import copy
import json
import math
from dataclasses import fields

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from controller_fmu.laws.asmc import (
    XBAR_OFFSET_DEFAULT,
    XBAR_SCALE_DEFAULT,
    ASMCLaw,
    ASMCParams,
    make_law,
)
from controller_fmu.laws.common import h_gate, sat_l, sign, thrust_and_angles
from controller_fmu.position_asmc import PositionASMC

G = 9.81
W_CIRCLE = math.pi / 20


def inputs(xd=(0, 0, 0), vd=(0, 0, 0), ad=(0, 0, 0), psi=(0, 0, 0), x=(0, 0, 0), v=(0, 0, 0)):
    return [float(a) for a in (*xd, *vd, *ad, *psi, *x, *v)]


def circle(t, dx=(0.0, 0.0, 0.0)):
    """Trajectory outputs of the paper's circle at t, with the vehicle at the reference + dx."""
    w = W_CIRCLE
    c, s = math.cos(w * t), math.sin(w * t)
    p = [0.5 * c, 0.5 * s, 3 - 2 * c]
    v = [-0.5 * w * s, 0.5 * w * c, 2 * w * s]
    a = [-0.5 * w * w * c, -0.5 * w * w * s, 2 * w * w * c]
    return p + v + a + [s, w * c, -w * w * s] + [pi + d for pi, d in zip(p, dx, strict=True)] + v


# -- primitives -------------------------------------------------------------------------
def test_sat_h_and_sign_hand_values():
    assert [sat_l(e, 0.5) for e in (-2.0, -0.5, -0.3, 0.0, 0.3, 0.5, 2.0)] == [
        -0.5, -0.5, -0.3, 0.0, 0.3, 0.5, 0.5
    ]  # fmt: skip
    # eq. (6): 1 strictly inside the constraint, 0 on and beyond it
    assert [h_gate(e, 0.5) for e in (-0.6, -0.5, -0.49, 0.0, 0.49, 0.5, 0.6)] == [
        0, 0, 1, 1, 1, 0, 0
    ]  # fmt: skip
    assert [sign(x) for x in (-3.0, 0.0, 2.0)] == [-1, 0, 1]


def test_sliding_surface_hand_computed():
    law = ASMCLaw(ASMCParams())
    u = inputs(xd=(1.0, -0.2, 3.0), vd=(0.1, 0.0, 0.2), x=(0.9, 0.6, 3.1), v=(0.0, 0.1, 0.0))
    (ex, dex, sx, hx), (ey, dey, sy, hy), (ez, dez, sz, hz) = law.sliding(u)
    assert_allclose([ex, ey, ez], [0.1, -0.8, -0.1], rtol=0, atol=1e-15)
    assert_allclose([dex, dey, dez], [0.1, -0.1, 0.2], rtol=0, atol=1e-15)
    # s1 = de1 + sigma sat_L(e1), sigma = (2.8, 1.8, 3), E_max = 0.5
    assert_allclose([sx, sy, sz], [0.1 + 0.28, -0.1 - 0.9, 0.2 - 0.3], rtol=0, atol=1e-14)
    assert (hx, hy, hz) == (1.0, 0.0, 1.0)


def test_command_hand_computed():
    """W = 0 (active preset), adaptation off: a, u1, T, phid, thetad by hand."""
    law = ASMCLaw(ASMCParams(preset=1, adapt=0))
    u = inputs(
        xd=(1.0, -0.2, 3.0), vd=(0.1, 0.0, 0.2), ad=(0.05, 0.0, -0.1), psi=(0.3, 0.0, 0.0),
        x=(0.9, 0.6, 3.1), v=(0.0, 0.1, 0.0),
    )  # fmt: skip
    T, phid, thetad, *F = law.step(0.0, 1e-3, u)
    assert F == [0.0, 0.0, 0.0]
    ax = 0.05 + 2.8 * 0.1 + 0.25 * math.tanh(10 * 0.38) + 0.01
    ay = 0.0 + 0.0 + 0.25 * math.tanh(10 * -1.0) - 0.01  # H_y = 0 (|e_y| > E_max)
    az = -0.1 + 3 * 0.2 + 20.5 * math.tanh(1 * -0.1) - 0.01
    u1 = 1.5 * np.array([ax, ay, az + G])
    assert_allclose(T, np.linalg.norm(u1), rtol=1e-14, atol=0)
    # the thrust direction R(phid, thetad, psid) e_z is u1 / |u1|
    # (ZYX angles, docs/model.md, Euler angles and rotation matrix)
    Rm = Rotation.from_euler("ZYX", [0.3, thetad, phid]).as_matrix()
    assert_allclose(Rm[:, 2], u1 / np.linalg.norm(u1), rtol=0, atol=1e-14)


# -- thrust and angles (sign convention: docs/controllers.md, Thrust and angle extraction) --
def test_hover_gives_weight_and_level_attitude():
    law = ASMCLaw(ASMCParams(preset=1))
    T, phid, thetad, *_ = law.step(0.0, 1e-3, inputs(xd=(1, 2, 3), x=(1, 2, 3)))
    assert_allclose([T, phid, thetad], [1.5 * G, 0.0, 0.0], rtol=1e-15, atol=0)
    assert law.initial_outputs(0.0) == (1.5 * G, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_force_direction_signs():
    """z up, x forward, y left, R = Rz Ry Rx: thrust R e_z = [c(phi) s(theta), -s(phi), ...].

    So a force towards +x needs thetad > 0 (nose down) and one towards +y needs phid < 0.
    """
    mg = 1.5 * G
    T, phid, thetad = thrust_and_angles(2.0, 0.0, mg, 0.0, 0.1 * mg, 0.5)
    assert thetad > 0 and phid == 0.0
    T, phid, thetad = thrust_and_angles(0.0, 2.0, mg, 0.0, 0.1 * mg, 0.5)
    assert phid < 0 and thetad == 0.0
    # with yaw pi/2 a +y force is "forward": thetad > 0
    T, phid, thetad = thrust_and_angles(0.0, 2.0, mg, math.pi / 2, 0.1 * mg, 0.5)
    assert thetad > 0 and abs(phid) < 1e-15
    # the law: the vehicle behind (x < xd) and to the left (y > yd) of the reference
    law = ASMCLaw(ASMCParams(preset=1, adapt=0))
    _, phid, thetad, *_ = law.step(0.0, 1e-3, inputs(xd=(1, 0, 3), x=(0.9, 0.1, 3)))
    assert thetad > 0 and phid > 0


def test_tilt_clip_keeps_thrust():
    T, phid, thetad = thrust_and_angles(10.0, 0.0, 1.0, 0.0, 1.0, 0.5)
    assert_allclose([T, thetad, phid], [math.sqrt(101.0), 0.5, 0.0], rtol=1e-15, atol=0)
    T, phid, thetad = thrust_and_angles(0.0, 10.0, 1.0, 0.0, 1.0, 0.5)
    assert_allclose([T, phid], [math.sqrt(101.0), -0.5], rtol=1e-15, atol=0)
    # T_min: free fall demanded (u1 = 0) -> T = T_min = 0.1 m_nom g, level
    law = ASMCLaw(ASMCParams(preset=1, adapt=0))
    out = law.step(0.0, 1e-3, inputs(ad=(0, 0, -G)))
    assert_allclose(out[:3], [0.1 * 1.5 * G, 0.0, 0.0], rtol=1e-15, atol=0)


# -- network behaviour ------------------------------------------------------------------
def test_command_uses_the_network_at_t_then_adapts():
    law = ASMCLaw(ASMCParams(preset=1, seed=3))
    u = circle(1.0, dx=(-0.05, 0.02, -0.1))
    twin = copy.deepcopy(law.net)
    F_t = twin.estimate(law.xbar(u))
    out = law.step(1.0, 1e-3, u)
    assert list(out[3:]) == list(F_t) == [0.0, 0.0, 0.0]  # W(t0) = 0
    assert law.net.get_state() != twin.get_state()  # then advanced over h
    out2 = law.step(1.001, 1e-3, u)
    assert max(map(abs, out2[3:])) > 0


def test_adapt_zero_freezes_the_network():
    law = ASMCLaw(ASMCParams(preset=1, adapt=0, seed=2))
    before = json.dumps(law.get_state())
    for k in range(200):
        law.step(k * 1e-3, 1e-3, circle(k * 1e-3, dx=(0.1, -0.1, 0.2)))
    state = law.get_state()
    state.pop("F_hat")
    ref = json.loads(before)
    ref.pop("F_hat")
    assert state == ref


def test_active_preset_learns_a_constant_offset():
    """Vehicle 0.1 m below the reference for 2 s: Fhat_z grows positive (more thrust)."""
    law = ASMCLaw(ASMCParams(preset=1, seed=1))
    for k in range(2000):
        out = law.step(k * 1e-3, 1e-3, circle(5.0, dx=(0.0, 0.0, -0.1)))
    assert out[5] > 0.05
    frozen = ASMCLaw(ASMCParams(preset=1, seed=1, a4=0.0))
    for k in range(200):
        out = frozen.step(k * 1e-3, 1e-3, circle(5.0, dx=(0.0, 0.0, -0.1)))
    assert out[3:] == (0.0, 0.0, 0.0)


def test_paper_preset_is_inert_on_the_circle_and_active_is_not():
    """docs/controllers.md, Presets: sum Phi along the circle ~ 3e-4 (median over seeds)
    for the paper preset."""
    ts = np.linspace(0.0, 40.0, 41)
    U = [circle(t) for t in ts]
    mean_sum = {0: [], 1: []}
    max_F = {0: [], 1: []}
    for preset in (0, 1):
        for seed in range(100):
            law = ASMCLaw(ASMCParams(preset=preset, seed=seed))
            sums, Fs = [], []
            for u in U:
                F = law.net.estimate(law.xbar(u))
                sums.append(law.net.phi_sum())
                Fs.append(max(map(abs, F)))
            mean_sum[preset].append(np.mean(sums))
            max_F[preset].append(max(Fs))
    assert 1e-4 < np.median(mean_sum[0]) < 1e-3
    assert np.median(max_F[0]) < 1e-2
    assert min(mean_sum[1]) > 1.0  # active: every draw covers the circle
    assert max(max_F[1]) == 0.0  # ... and starts from W = 0


# -- parameters --------------------------------------------------------------------------
def test_preset_adaptation_gains_and_override():
    assert ASMCParams().adaptation_gains() == (0.005, 0.009, 0.2)
    assert ASMCParams(preset=1).adaptation_gains() == (5.0, 0.009, 0.2)
    assert ASMCParams(preset=1, a4=2.0, a6=0.0).adaptation_gains() == (2.0, 0.009, 0.0)
    assert ASMCParams(preset=0, a5=1.0).adaptation_gains() == (0.005, 1.0, 0.2)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"sigma_x": -1.0}, r"sigma_x=-1\.0 .*> 0"),
        ({"a2_z": 0.0}, r"a2_z=0\.0 .*> 0"),
        ({"a3_y": -0.1}, r"a3_y=-0\.1 .*>= 0"),
        ({"a4": -0.5}, r"a4=-0\.5 .*-1 for the preset"),
        ({"E_max": float("nan")}, r"E_max=nan .*finite"),
        ({"tilt_max": 2.0}, r"tilt_max=2\.0 .*pi/2"),
        ({"n_neurons": 0}, r"n_neurons=0 .*1\.\.1000"),
        ({"n_neurons": 2.5}, r"n_neurons=2\.5 .*integer"),
        ({"preset": 2}, r"preset=2 .*0 \(paper\) or 1 \(active\)"),
        ({"adapt": 3}, r"adapt=3 .*0 or 1"),
        ({"seed": -1}, r"seed=-1 .*>= 0"),
        ({"rho_min": 0.0}, r"rho_min=0\.0 .*> 0"),
        ({"xbar_scale": (1.0,) * 11 + (0.0,)}, r"xbar_scale=.*> 0"),
        ({"xbar_offset": (0.0,) * 3}, r"xbar_offset=.*12 numbers"),
    ],
)
def test_bad_parameters_are_refused_with_name_value_and_rule(kw, match):
    with pytest.raises(ValueError, match=match):
        ASMCParams(**kw)


def test_unknown_parameter_is_refused():
    with pytest.raises(ValueError, match="unknown parameter.*sigma_w"):
        make_law({"sigma_w": 1.0})


def test_state_round_trip_continues_bit_identically():
    law = ASMCLaw(ASMCParams(preset=1, seed=4))
    ts = [k * 1e-3 for k in range(400)]
    for t in ts[:200]:
        law.step(t, 1e-3, circle(t, dx=(0.02, -0.03, 0.1)))
    state = json.loads(json.dumps(law.get_state()))
    twin = ASMCLaw(ASMCParams(preset=1, seed=99))
    twin.set_state(state)
    for t in ts[200:]:
        u = circle(t, dx=(0.02, -0.03, 0.1))
        assert law.step(t, 1e-3, u) == twin.step(t, 1e-3, u)
    assert law.get_state() == twin.get_state()


def test_same_seed_same_draw():
    a, b = ASMCLaw(ASMCParams(seed=5)), ASMCLaw(ASMCParams(seed=5))
    assert a.get_state() == b.get_state()
    assert ASMCLaw(ASMCParams(seed=6)).get_state() != a.get_state()


# -- FMU declarations --------------------------------------------------------------------
def test_fmu_declarations_match_the_law():
    assert tuple(v.name for v in PositionASMC.INPUTS) == ASMCLaw.INPUTS
    assert tuple(v.name for v in PositionASMC.OUTPUTS) == ASMCLaw.OUTPUTS
    assert ASMCLaw.OUTPUTS[:3] == ("T", "phid", "thetad")
    assert all(v.interval for v in PositionASMC.OUTPUTS)
    assert all(v.unit and v.description for v in PositionASMC.INPUTS + PositionASMC.OUTPUTS)
    params = {v.name: v for v in PositionASMC.PARAMETERS}
    assert set(params) == {f.name for f in fields(ASMCParams)}
    assert all(v.unit and v.description for v in params.values())
    for n in ("n_neurons", "seed", "preset", "adapt"):
        assert params[n].type == "Integer"
    assert params["xbar_offset"].shape == (12,)
    assert params["xbar_offset"].scalar_names()[0] == "xbar_offset[1]"
    # the FMU's start values are the dataclass defaults
    law = make_law({n: v.start for n, v in params.items()})
    assert law.params == ASMCParams()
    assert law.params.xbar_offset == XBAR_OFFSET_DEFAULT
    assert_allclose(XBAR_SCALE_DEFAULT[3:6], [0.5 * W_CIRCLE, 0.5 * W_CIRCLE, 2 * W_CIRCLE])

"""Gaussian RBF network and the adaptation of eqs. (22)-(24)
(docs/controllers.md, Adaptation laws)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu.laws.rbf import (
    PRESET_ACTIVE,
    PRESET_PAPER,
    RBFNet,
    RBFNetNumpy,
    draw_initial,
    project_rho,
)

# tiny network: 2 neurons, 3 inputs
W0 = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
C0 = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
RHO0 = [1.0, 2.0]
X0 = [1.0, 1.0, 0.0]


def tiny():
    return RBFNet(W0, C0, RHO0, rho_min=0.1)


def test_estimate_hand_computed():
    net = tiny()
    F = net.estimate(X0)
    # ||x - c1||^2 = 2, ||x - c2||^2 = 1 -> Phi = [e^-2, e^(-1/4)]
    p1, p2 = math.exp(-2.0), math.exp(-0.25)
    assert_allclose(net.phi, [p1, p2], rtol=1e-14, atol=0)
    assert_allclose(F, [1 * p1 + 4 * p2, 2 * p1 + 5 * p2, 3 * p1 + 6 * p2], rtol=1e-14, atol=0)
    assert_allclose(net.phi_sum(), p1 + p2, rtol=1e-14, atol=0)


def test_one_adaptation_step_hand_computed():
    net = tiny()
    net.estimate(X0)
    h, tau, (a4, a5, a6) = 0.01, (0.5, -0.25, 0.1), (2.0, 3.0, 4.0)
    net.adapt(h, *tau, a4, a5, a6)
    x, W, c, rho = np.array(X0), np.array(W0), np.array(C0), np.array(RHO0)
    d = x - c
    d2 = (d**2).sum(1)
    phi = np.exp(-d2 / rho**2)
    g = W @ np.array(tau)  # (W tau)_j
    dW = a4 * np.outer(phi, tau)  # eq. (22)
    dc = a5 * (g * phi * 2 / rho**2)[:, None] * d  # eq. (23): g_j dPhi_j/dc_j
    drho = a6 * g * phi * 2 * d2 / rho**3  # eq. (24): g_j dPhi_j/drho_j
    assert_allclose(net.W, W + h * dW, rtol=1e-14, atol=1e-15)
    assert_allclose(net.c, c + h * dc, rtol=1e-14, atol=1e-15)
    assert_allclose(net.rho, rho + h * drho, rtol=1e-14, atol=1e-15)


def test_adaptation_is_the_gradient_of_tau_dot_fhat():
    """dc and drho follow d(tau . Fhat)/dc, d(tau . Fhat)/drho (finite differences)."""
    rng = np.random.default_rng(5)
    W, c = rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, (3, 4))
    rho = rng.uniform(1, 2, 3)
    x = rng.uniform(-1, 1, 4)
    tau = np.array([0.3, -0.7, 0.2])

    def J(c, rho):
        phi = np.exp(-((x - c) ** 2).sum(1) / rho**2)
        return tau @ (W.T @ phi)

    eps = 1e-6
    gc = np.zeros_like(c)
    for idx in np.ndindex(c.shape):
        e = np.zeros_like(c)
        e[idx] = eps
        gc[idx] = (J(c + e, rho) - J(c - e, rho)) / (2 * eps)
    gr = np.array(
        [
            (J(c, rho + eps * np.eye(3)[j]) - J(c, rho - eps * np.eye(3)[j])) / (2 * eps)
            for j in range(3)
        ]
    )
    net = RBFNet(W.tolist(), c.tolist(), rho.tolist(), 0.1)
    net.estimate(x.tolist())
    h, a5, a6 = 1e-3, 0.7, 0.3
    net.adapt(h, *tau, 0.0, a5, a6)
    assert_allclose((np.array(net.c) - c) / (h * a5), gc, rtol=1e-6, atol=1e-9)
    assert_allclose((np.array(net.rho) - rho) / (h * a6), gr, rtol=1e-6, atol=1e-9)


def test_python_and_numpy_implementations_agree():
    rng = np.random.default_rng(11)
    W = rng.uniform(-1, 1, (9, 3)).tolist()
    c = rng.uniform(-1, 1, (9, 12)).tolist()
    rho = rng.uniform(2, 4, 9).tolist()
    a, b = RBFNet(W, c, rho, 0.1), RBFNetNumpy(W, c, rho, 0.1)
    for _ in range(50):
        x = rng.uniform(-1, 1, 12).tolist()
        tau = rng.uniform(-1, 1, 3).tolist()
        assert_allclose(a.estimate(x), b.estimate(x), rtol=1e-12, atol=1e-14)
        a.adapt(1e-2, *tau, 5.0, 0.5, 0.5)
        b.adapt(1e-2, *tau, 5.0, 0.5, 0.5)
    sa, sb = a.get_state(), b.get_state()
    for k in ("W", "c", "rho"):
        assert_allclose(sa[k], sb[k], rtol=1e-12, atol=1e-14)


def test_projection_keeps_rho_above_rho_min():
    assert project_rho(0.05, 0.1) == 0.1
    assert project_rho(-0.05, 0.1) == -0.1
    assert project_rho(0.0, 0.1) == 0.1
    assert project_rho(-0.3, 0.1) == -0.3
    # g_j = (W tau)_j = -1 drives both widths towards 0 and, in one large step, through it
    # (to about -/+11.9): each is stopped at the edge of its own side
    net = RBFNet([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [[0.5], [0.5]], [0.2, -0.2], rho_min=0.15)
    net.estimate([0.0])
    net.adapt(1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 100.0)
    assert net.rho[0] == pytest.approx(0.15, abs=0)
    assert net.rho[1] == pytest.approx(-0.15, abs=0)
    # the initial draw is projected too
    _, _, rho = draw_initial(500, 12, PRESET_PAPER, 3, 0.1)
    assert min(abs(r) for r in rho) >= 0.1
    assert RBFNet([[0, 0, 0]], [[0.0]], [0.01], 0.1).rho == [0.1]


def test_draw_is_seeded_and_follows_the_presets():
    a = draw_initial(9, 12, PRESET_PAPER, 7, 0.1)
    b = draw_initial(9, 12, PRESET_PAPER, 7, 0.1)
    c = draw_initial(9, 12, PRESET_PAPER, 8, 0.1)
    assert a == b
    assert a != c
    W, C, rho = (np.array(v) for v in a)
    assert W.shape == (9, 3) and C.shape == (9, 12) and rho.shape == (9,)
    assert np.all(np.abs(W) <= 1) and np.all(np.abs(C) <= 1) and np.all(np.abs(rho) <= 1)
    W, C, rho = (np.array(v) for v in draw_initial(9, 12, PRESET_ACTIVE, 7, 0.1))
    assert np.all(W == 0)
    assert np.all((rho >= 2) & (rho <= 4))
    assert np.all(np.abs(C) <= 1)
    # same seed, same centres in both presets (c is drawn first)
    assert_allclose(C, np.array(a[1]), rtol=0, atol=0)
    with pytest.raises(ValueError, match="preset=3"):
        draw_initial(9, 12, 3, 0, 0.1)


def test_state_round_trip_continues_bit_identically():
    rng = np.random.default_rng(2)
    W, c, rho = draw_initial(9, 12, PRESET_ACTIVE, 4, 0.1)
    net = RBFNet(rng.uniform(-1, 1, (9, 3)).tolist(), c, rho, 0.1)
    xs = rng.uniform(-1, 1, (20, 12)).tolist()
    for x in xs[:10]:
        net.estimate(x)
        net.adapt(1e-3, 0.1, 0.2, -0.3, 5.0, 0.5, 0.5)
    state = json.loads(json.dumps(net.get_state()))
    twin = RBFNet([[0.0] * 3] * 9, [[0.0] * 12] * 9, [1.0] * 9, 0.1)
    twin.set_state(state)
    for x in xs[10:]:
        assert net.estimate(x) == twin.estimate(x)
        net.adapt(1e-3, 0.1, 0.2, -0.3, 5.0, 0.5, 0.5)
        twin.adapt(1e-3, 0.1, 0.2, -0.3, 5.0, 0.5, 0.5)
    assert net.get_state() == twin.get_state()
    with pytest.raises(ValueError, match="neurons"):
        RBFNet([[0.0] * 3], [[0.0] * 12], [1.0], 0.1).set_state(state)

"""Adaptive RBFNN state-constrained sliding-mode position controller (eqs. 6-12, 22-24).

docs/controllers.md#proposed-position-controller.

World frame, z up (docs/model.md#world-and-body-frames). Per axis i:

    e1 = x1d - x1,  de1 = dx1d - dx1,  s1 = de1 + sigma sat_L(e1)    (limit E_max)
    H  = 1 if |e1| < E_max else 0                                      (eq. 6)
    a  = ddx1d + sigma H de1 + Fhat + a1 tanh(a2 s1) + a3 sign(s1)     (eq. 9, f1 dropped)
    u1 = m_nom (a + [0, 0, g])                                         (gravity fed forward)

then T, phid, thetad from u1 and psid by
:func:`controller_fmu.laws.common.thrust_and_angles` with T_min = 0.1 m_nom g.
Fhat = W^T Phi(xbar) is the RBF network of :mod:`controller_fmu.laws.rbf` on
xbar = [x1d, dx1d, x1, dx1] (12 inputs, world velocity).

Presets (``preset``):

- 0 ``paper``: xbar raw, W, c, rho uniform [-1, 1], a4 = 0.005, a5 = 0.009,
  a6 = 0.2 (paper §4). This network is inert on the circle: sum Phi ~ 3e-4
  (median over 500 seeds of its mean along the circle), Fhat ~ 0.
- 1 ``active``: xbar normalised, (xbar - xbar_offset) / xbar_scale (defaults:
  the circle's centre and half-range, so the reference spans [-1, 1]), c
  uniform [-1, 1], W = 0, rho uniform [2, 4], a4 = 5 and the paper's a5 = 0.009,
  a6 = 0.2 (closed-loop RMS changed by < 3 % for a5, a6 anywhere in 0 ... 2).

``a4``, ``a5``, ``a6`` default to -1, meaning "the preset's value"; any value
>= 0 overrides the preset. ``adapt`` = 0 freezes W, c and rho.

Timing (docs/timing.md#controllers): ``step(t, h, u)`` computes the command from the inputs at t
and the network at t, then advances the network by one explicit Euler step
over h with the same inputs, and returns the command (held on [t, t + h)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import itemgetter

from fmu_base.errors import StepError
from fmu_base.params import check_flag, check_positive, invalid, params_from

from .common import (
    POS_V,
    POS_X,
    POSITION_OUTPUTS,
    REF_A,
    REF_PSI,
    REF_V,
    REF_X,
    NominalModel,
    NominalPositionLaw,
    h_gate,
    sat_l,
    sign,
    thrust_and_angles,
)
from .rbf import PRESET_ACTIVE, PRESET_PAPER, PRESETS, RBFNet, draw_initial

N_XBAR = 12
#: xbar = [xd yd zd vxd vyd vzd x y z vx vy vz] picked from the inputs (one C call per step)
_XBAR_FROM_INPUTS = itemgetter(*range(REF_X, REF_X + 3), *range(REF_V, REF_V + 3),
                               *range(POS_X, POS_X + 3), *range(POS_V, POS_V + 3))

_W = math.pi / 20.0  # the circle's angular rate (docs/trajectories.md#circle)
#: xbar = [xd yd zd vxd vyd vzd x y z vx vy vz]: centre and half-range of the circle
XBAR_OFFSET_DEFAULT = (0.0, 0.0, 3.0, 0.0, 0.0, 0.0) * 2
XBAR_SCALE_DEFAULT = (0.5, 0.5, 2.0, 0.5 * _W, 0.5 * _W, 2.0 * _W) * 2

#: adaptation gains (a4, a5, a6) of each preset
PRESET_GAINS = {
    PRESET_PAPER: (0.005, 0.009, 0.2),
    PRESET_ACTIVE: (5.0, 0.009, 0.2),
}

@dataclass(frozen=True)
class ASMCParams(NominalModel):
    """Parameters of the position controller (docs/controllers.md#parameters-of-positionasmc).

    ``m_nom``, ``g`` and ``tilt_max`` come from :class:`NominalModel`.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the rule it breaks.
    """

    sigma_x: float = 2.8
    sigma_y: float = 1.8
    sigma_z: float = 3.0
    a1_x: float = 0.25
    a1_y: float = 0.25
    a1_z: float = 20.5
    a2_x: float = 10.0
    a2_y: float = 10.0
    a2_z: float = 1.0
    a3_x: float = 0.01
    a3_y: float = 0.01
    a3_z: float = 0.01
    a4: float = -1.0
    a5: float = -1.0
    a6: float = -1.0
    E_max: float = 0.5
    n_neurons: int = 9
    rho_min: float = 0.1
    seed: int = 0
    preset: int = PRESET_PAPER
    adapt: int = 1
    xbar_offset: tuple = XBAR_OFFSET_DEFAULT
    xbar_scale: tuple = XBAR_SCALE_DEFAULT

    def validate(self):
        """Gains, limits and switches (coercion: :class:`fmu_base.params.Parameters`)."""
        super().validate()
        check_positive(self, "sigma_x", "sigma_y", "sigma_z", "a2_x", "a2_y", "a2_z")
        check_positive(self, "a1_x", "a1_y", "a1_z", "a3_x", "a3_y", "a3_z", allow_zero=True)
        check_positive(self, "E_max", "rho_min", "xbar_scale")
        for n in ("a4", "a5", "a6"):
            v = getattr(self, n)
            if not (v == -1.0 or v >= 0.0):
                raise invalid(n, v, "it must be >= 0, or -1 for the preset's value")
        if not 1 <= self.n_neurons <= 1000:
            raise invalid("n_neurons", self.n_neurons, "it must be in 1..1000")
        if self.seed < 0:
            raise invalid("seed", self.seed, "it must be >= 0")
        if self.preset not in PRESETS:
            raise invalid("preset", self.preset, "it must be 0 (paper) or 1 (active)")
        check_flag(self, "adapt")

    def adaptation_gains(self) -> tuple[float, float, float]:
        """Effective (a4, a5, a6): each -1 replaced by the preset's value."""
        pre = PRESET_GAINS[self.preset]
        own = (self.a4, self.a5, self.a6)
        return tuple(p if v == -1.0 else v for v, p in zip(own, pre, strict=True))


class ASMCLaw(NominalPositionLaw):
    """The adaptive constrained SMC position law (law contract of :mod:`fmu_base.slave`).

    Parameters
    ----------
    params : ASMCParams
    """

    #: The role's outputs (docs/ports.md), then the RBF estimate used for the command (extra,
    #: for reports)
    OUTPUTS = (*POSITION_OUTPUTS, "Fhat_x", "Fhat_y", "Fhat_z")

    def __init__(self, params: ASMCParams):
        super().__init__(params)
        p = params
        self._sigma = (p.sigma_x, p.sigma_y, p.sigma_z)
        self._a1 = (p.a1_x, p.a1_y, p.a1_z)
        self._a2 = (p.a2_x, p.a2_y, p.a2_z)
        self._a3 = (p.a3_x, p.a3_y, p.a3_z)
        self._a456 = p.adaptation_gains()
        self._adapt = bool(p.adapt)
        self._normalise = p.preset == PRESET_ACTIVE
        self._off = p.xbar_offset
        self._scale = p.xbar_scale
        W, c, rho = draw_initial(p.n_neurons, N_XBAR, p.preset, p.seed, p.rho_min)
        self.net = RBFNet(W, c, rho, p.rho_min)
        self.F_hat = (0.0, 0.0, 0.0)

    # -- law contract ---------------------------------------------------------
    def initial_outputs(self, t0: float):
        """Hover command at t0: (m_nom g, 0, 0) and Fhat = 0 (no input seen yet)."""
        return (self.m_nom * self.g, 0.0, 0.0, 0.0, 0.0, 0.0)

    def xbar(self, u):
        """Network input [x1d, dx1d, x1, dx1] from the inputs, normalised for the active preset."""
        xb = _XBAR_FROM_INPUTS(u)
        if self._normalise:
            xb = [(a - o) / k for a, o, k in zip(xb, self._off, self._scale)]  # noqa: B905
        return xb

    def step(self, t: float, h: float, u):
        """Command from the inputs and network at t, then one Euler step of the adaptation.

        Returns
        -------
        (T, phid, thetad, Fhat_x, Fhat_y, Fhat_z) : tuple of float
        """
        L = self.params.E_max
        F = self.net.estimate(self.xbar(u))
        if not all(map(math.isfinite, F)):  # pragma: no cover - needs a diverged network
            raise StepError(f"RBF estimate Fhat={F} is not finite")
        a = [0.0, 0.0, 0.0]
        th = [0.0, 0.0, 0.0]
        tanh = math.tanh
        for i in range(3):
            e = u[REF_X + i] - u[POS_X + i]
            de = u[REF_V + i] - u[POS_V + i]
            sg = self._sigma[i]
            s = de + sg * sat_l(e, L)
            ti = tanh(self._a2[i] * s)
            th[i] = ti
            a[i] = (
                u[REF_A + i] + sg * h_gate(e, L) * de + F[i] + self._a1[i] * ti
                + self._a3[i] * sign(s)
            )  # fmt: skip
        m = self.m_nom
        T, phid, thetad = thrust_and_angles(
            m * a[0], m * a[1], m * (a[2] + self.g), u[REF_PSI], self.t_min, self.tilt_max
        )
        if self._adapt:
            a4, a5, a6 = self._a456
            self.net.adapt(h, th[0], th[1], th[2], a4, a5, a6)
        self.F_hat = F
        return (T, phid, thetad, F[0], F[1], F[2])

    def get_state(self) -> dict:
        """W, c, rho (JSON lists) and the last Fhat."""
        st = self.net.get_state()
        st["F_hat"] = list(self.F_hat)
        return st

    def set_state(self, state: dict):
        self.net.set_state(state)
        self.F_hat = tuple(float(x) for x in state.get("F_hat", (0.0, 0.0, 0.0)))

    # -- diagnostics ----------------------------------------------------------
    def sliding(self, u):
        """(e1, de1, s1, H) per axis for the inputs ``u``; no state change (tests, reports)."""
        out = []
        L = self.params.E_max
        for i in range(3):
            e = u[REF_X + i] - u[POS_X + i]
            de = u[REF_V + i] - u[POS_V + i]
            out.append((e, de, de + self._sigma[i] * sat_l(e, L), h_gate(e, L)))
        return out


def make_law(params: dict) -> ASMCLaw:
    """Law from an FMU parameter dict (names as in :class:`ASMCParams`)."""
    return ASMCLaw(params_from(ASMCParams, params))

"""Model-free iterative sliding-mode attitude controller, eq. (33).

docs/controllers.md#mfismc-control-law.

With x_l = [phi, theta, psi, p, q, r] (measured), the set-points
x3d = [phid_f, thetad_f, psid] (phid and thetad through the tracking
differentiator of :mod:`controller_fmu.laws.td`, psid's derivatives from the
trajectory), per axis

    e3  = x3d - x3,   de3 = dx3d - x4   (the paper's approximation)
    s2  = tau sat_L(e3) + de3            (limit E3_max)
    H1  = 1 if |e3| < E3_max else 0
    M   = G^-1 (ddx3d - F1 x_l + tau H1 de3 + k1 tanh(k2 s2) + k3 sign(s2))    (33)

F1 (3 x 6) and G (3 x 3) come from the approximate model dx4 = F1 x_l + G u
that Algorithm 1 identifies; their shipped defaults live in
``controller_fmu/data/mfismc_defaults.json`` (see :func:`load_defaults`).
G^-1 is computed once, at construction; a G with condition number above
:data:`COND_MAX` (or singular, or not finite) is refused.

Timing (docs/timing.md#controllers): ``step(t, h, u)`` computes M from the inputs at t and the
differentiator at t, then advances the differentiator over h.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_base.errors import StepError
from fmu_base.params import Parameters, check_positive, invalid, params_from

from .common import (
    ATT_DDPSI,
    ATT_DPSI,
    ATT_REF,
    ATT_XL,
    ATTITUDE_INPUTS,
    ATTITUDE_OUTPUTS,
    h_gate,
    sat_l,
    sign,
)
from .td import TD2

COND_MAX = 1e6
DEFAULTS_PATH = Path(__file__).resolve().parent.parent / "data" / "mfismc_defaults.json"


def load_defaults(path=None) -> dict:
    """Shipped F1 and G of the MFISMC.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        JSON file with ``F1`` (3 x 6), ``G`` (3 x 3) nested lists and a
        ``source`` string; default :data:`DEFAULTS_PATH`.

    Returns
    -------
    dict
        ``{"F1": [[...] * 6] * 3, "G": [[...] * 3] * 3, "source": str}``.

    Raises
    ------
    ValueError
        When a matrix is missing or has the wrong shape.
    """
    path = DEFAULTS_PATH if path is None else Path(path)
    with open(path, encoding="utf-8") as f:
        d = json.load(f)
    for key, (nr, nc) in (("F1", (3, 6)), ("G", (3, 3))):
        m = d.get(key)
        if not (isinstance(m, list) and len(m) == nr and all(len(r) == nc for r in m)):
            raise ValueError(f"{path}: {key} must be a {nr} x {nc} nested list, got {m!r}")
        d[key] = [[float(x) for x in r] for r in m]
    d.setdefault("source", "")
    return d


def _flat(m) -> tuple:
    return tuple(float(x) for row in m for x in row)


_DEFAULTS = load_defaults()
F1_DEFAULT = _flat(_DEFAULTS["F1"])
G_DEFAULT_MATRIX = _flat(_DEFAULTS["G"])


@dataclass(frozen=True)
class MFISMCParams(Parameters):
    """Parameters of the attitude MFISMC (names: docs/ports.md#parameter-names; paper §4 gains).

    ``F1`` is 3 x 6 and ``G`` 3 x 3, both flat and row major (FMI names
    ``F1[1,1]`` ... ``F1[3,6]``, ``G[1,1]`` ... ``G[3,3]``).

    Raises
    ------
    ValueError
        Naming the parameter, its value and the rule it breaks; for G, its
        condition number.
    """

    F1: tuple = F1_DEFAULT
    G: tuple = G_DEFAULT_MATRIX
    tau_phi: float = 5.0
    tau_theta: float = 5.0
    tau_psi: float = 5.0
    k1_phi: float = 5.0
    k1_theta: float = 5.0
    k1_psi: float = 5.0
    k2_phi: float = 10.0
    k2_theta: float = 9.0
    k2_psi: float = 10.0
    k3_phi: float = 1.0
    k3_theta: float = 1.0
    k3_psi: float = 1.0
    E3_max: float = 0.5
    td_bandwidth: float = 40.0

    def validate(self):
        """Gains, limits and G (coercion: :class:`fmu_base.params.Parameters`)."""
        check_positive(self, "tau_phi", "tau_theta", "tau_psi", "k2_phi", "k2_theta", "k2_psi")
        check_positive(
            self, "k1_phi", "k1_theta", "k1_psi", "k3_phi", "k3_theta", "k3_psi", allow_zero=True
        )
        check_positive(self, "E3_max", "td_bandwidth")
        g_inverse(self.G)  # raises on an ill-conditioned G


def g_inverse(G) -> tuple:
    """G^-1 (flat, row major) of a flat 3 x 3 G, refusing an ill-conditioned one.

    Raises
    ------
    ValueError
        When G is not finite, singular, or its 2-norm condition number exceeds
        :data:`COND_MAX`; the message names G and its condition number.
    """
    A = np.array(G, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(A)):
        raise invalid("G", tuple(G), "it must be finite")
    with np.errstate(all="ignore"):
        cond = float(np.linalg.cond(A))
    if not (math.isfinite(cond) and cond <= COND_MAX):
        raise invalid(
            "G",
            tuple(G),
            f"its condition number {cond:.3g} exceeds {COND_MAX:.0e} "
            "(G must have rank 3 and be well conditioned)",
        )
    return tuple(float(x) for x in np.linalg.inv(A).ravel())


class MFISMCLaw:
    """The MFISMC attitude law (law contract of :mod:`fmu_base.slave`).

    Parameters
    ----------
    params : MFISMCParams
    """

    INPUTS = ATTITUDE_INPUTS
    #: The role's outputs (docs/ports.md), then the filtered set-points at t used for M (extra)
    OUTPUTS = (*ATTITUDE_OUTPUTS, "phid_f", "thetad_f", "dphid_f", "dthetad_f")

    def __init__(self, params: MFISMCParams):
        p = params
        self.params = p
        self.Ginv = g_inverse(p.G)
        self._F1 = (p.F1[0:6], p.F1[6:12], p.F1[12:18])
        self._Gi = (self.Ginv[0:3], self.Ginv[3:6], self.Ginv[6:9])
        self._tau = (p.tau_phi, p.tau_theta, p.tau_psi)
        self._k1 = (p.k1_phi, p.k1_theta, p.k1_psi)
        self._k2 = (p.k2_phi, p.k2_theta, p.k2_psi)
        self._k3 = (p.k3_phi, p.k3_theta, p.k3_psi)
        self.td_phi = TD2(p.td_bandwidth)
        self.td_theta = TD2(p.td_bandwidth)

    def initial_outputs(self, t0: float):
        """Zero torque at t0 (and zero filtered set-points: no input seen yet)."""
        return (0.0,) * len(self.OUTPUTS)

    def step(self, t: float, h: float, u):
        """Torque from the inputs and the differentiator at t, then advance the differentiator.

        Returns
        -------
        (Mx, My, Mz, phid_f, thetad_f, dphid_f, dthetad_f) : tuple of float
            The last four are the filtered set-points at t used for M.
        """
        try:
            fp, dfp, ddfp = self.td_phi.step(u[ATT_REF], h)
            ft, dft, ddft = self.td_theta.step(u[ATT_REF + 1], h)
        except ValueError as e:
            raise StepError(str(e)) from None
        x3d = (fp, ft, u[ATT_REF + 2])
        dx3d = (dfp, dft, u[ATT_DPSI])
        ddx3d = (ddfp, ddft, u[ATT_DDPSI])
        xl = u[ATT_XL]
        L = self.params.E3_max
        tanh = math.tanh
        v = [0.0, 0.0, 0.0]
        for i in range(3):
            e = x3d[i] - xl[i]
            de = dx3d[i] - xl[3 + i]
            ta = self._tau[i]
            s = ta * sat_l(e, L) + de
            f = self._F1[i]
            fx = (
                f[0] * xl[0] + f[1] * xl[1] + f[2] * xl[2]
                + f[3] * xl[3] + f[4] * xl[4] + f[5] * xl[5]
            )  # fmt: skip
            v[i] = (
                ddx3d[i] - fx + ta * h_gate(e, L) * de
                + self._k1[i] * tanh(self._k2[i] * s) + self._k3[i] * sign(s)
            )  # fmt: skip
        g0, g1, g2 = self._Gi
        v0, v1, v2 = v
        return (
            g0[0] * v0 + g0[1] * v1 + g0[2] * v2,
            g1[0] * v0 + g1[1] * v1 + g1[2] * v2,
            g2[0] * v0 + g2[1] * v1 + g2[2] * v2,
            fp,
            ft,
            dfp,
            dft,
        )

    def get_state(self) -> dict:
        """Both differentiators' states (JSON-serialisable)."""
        return {"td_phi": self.td_phi.get_state(), "td_theta": self.td_theta.get_state()}

    def set_state(self, state: dict):
        self.td_phi.set_state(state["td_phi"])
        self.td_theta.set_state(state["td_theta"])


def make_law(params: dict) -> MFISMCLaw:
    """Law from an FMU parameter dict (names as in :class:`MFISMCParams`)."""
    return MFISMCLaw(params_from(MFISMCParams, params))

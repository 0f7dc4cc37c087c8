"""Conventional position sliding-mode control (SMC) baseline.

docs/controllers.md#conventional-smc.

Per world axis, with e = xd − x, ė = ẋd − ẋ and the nominal model ẍ = a:

    s = ė + λ·e,        a = ẍd + λ·ė + k·sat(s/φ_b)

with sat(v) = clip(v, −1, 1), the boundary layer of half-width φ_b (m/s) that replaces
sign(s) to avoid chattering. Then ṡ = ẍd − ẍ + λ·ė = −k·sat(s/φ_b) + δ for a model error
δ, so |s| decreases at rate k − |δ| outside the layer and the surface is reached in
finite time when k > |δ|; on the surface e decays as e^(−λt). Inside the layer the law is
linear: a PD with kd = λ + k/φ_b, kp = λ·k/φ_b, error poles −λ and −k/φ_b.

Linear surface, no state constraint (no sat_L, no gate H) and no RBFNN: the proposed
controller (docs/controllers.md#proposed-position-controller) without its additions.
Default gains are the tuned ones of ``controller_fmu/data/baseline_gains.json``
(``quadfmu tune-baselines``, docs/experiments.md#baseline-tuning). The tuning starts
from hand-picked placeholders
(``orchestrator.study.tune_baselines.PLACEHOLDERS``): λ = 2, k = 1.5 m/s²,
φ_b = 0.5 m/s for x, y (poles −2, −3) and λ = 3, k = 3 m/s², φ_b = 0.3 m/s for z (poles
−3, −10); k is two orders above the paper's d1 amplitudes. x, y act through the attitude
loop (≈ 9 rad/s with the attitude PID): a faster x–y pole (−5, with
φ_b = 0.4, k = 2) ran into a 0.06 m limit cycle on the circle in a prototype with the
attitude PID, which is why the placeholders keep the x–y poles at ≤ 3 rad/s. No internal
state.
"""

from __future__ import annotations

from dataclasses import dataclass

from fmu_base.params import check_positive, params_from

from .common import (
    NominalModel,
    NominalPositionLaw,
    axis_names,
    axis_triple,
    load_baseline_gains,
)

#: the gain fields of this law in ``baseline_gains.json``
GAIN_FIELDS = (
    "lam_x", "lam_y", "lam_z", "k_x", "k_y", "k_z", "phi_x", "phi_y", "phi_z",
)  # fmt: skip
_DEFAULT_GAINS = load_baseline_gains("smc", GAIN_FIELDS)


@dataclass(frozen=True)
class PositionSMCParams(NominalModel):
    """Gains and nominal model of the conventional position SMC.

    The gain defaults are read from ``baseline_gains.json`` at import; ``m_nom``, ``g``
    and ``tilt_max`` come from :class:`NominalModel`.
    """

    lam_x: float = _DEFAULT_GAINS["lam_x"]
    lam_y: float = _DEFAULT_GAINS["lam_y"]
    lam_z: float = _DEFAULT_GAINS["lam_z"]
    k_x: float = _DEFAULT_GAINS["k_x"]
    k_y: float = _DEFAULT_GAINS["k_y"]
    k_z: float = _DEFAULT_GAINS["k_z"]
    phi_x: float = _DEFAULT_GAINS["phi_x"]
    phi_y: float = _DEFAULT_GAINS["phi_y"]
    phi_z: float = _DEFAULT_GAINS["phi_z"]

    def validate(self):
        """Gain signs, then the nominal model's rules."""
        check_positive(self, *axis_names("lam"), *axis_names("phi"))
        check_positive(self, *axis_names("k"), allow_zero=True)
        super().validate()


class PositionSMCLaw(NominalPositionLaw):
    """Boundary-layer SMC position law (stateless)."""

    def __init__(self, params: PositionSMCParams):
        super().__init__(params)
        self.lam = axis_triple(params, "lam")
        self.k = axis_triple(params, "k")
        self.inv_phi = tuple(1.0 / v for v in axis_triple(params, "phi"))

    def step(self, t, h, u):
        """Command from the inputs at t (no state to advance)."""
        xd, yd, zd, vxd, vyd, vzd, axd, ayd, azd, psid, _, _, x, y, z, vx, vy, vz = u
        lx, ly, lz = self.lam
        kx, ky, kz = self.k
        ix, iy, iz = self.inv_phi
        dx, dy, dz = vxd - vx, vyd - vy, vzd - vz
        sx = (dx + lx * (xd - x)) * ix
        sy = (dy + ly * (yd - y)) * iy
        sz = (dz + lz * (zd - z)) * iz
        return self.command(
            axd + lx * dx + kx * (1.0 if sx > 1.0 else -1.0 if sx < -1.0 else sx),
            ayd + ly * dy + ky * (1.0 if sy > 1.0 else -1.0 if sy < -1.0 else sy),
            azd + lz * dz + kz * (1.0 if sz > 1.0 else -1.0 if sz < -1.0 else sz),
            psid,
        )


def make_law(params: dict) -> PositionSMCLaw:
    """Conventional SMC law from an FMU parameter dict (law contract)."""
    return PositionSMCLaw(params_from(PositionSMCParams, params))

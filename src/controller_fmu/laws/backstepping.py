"""Position backstepping (BS) baseline on the nominal double integrator.

docs/controllers.md#backstepping.

Per world axis, the nominal model is ẍ = a (the desired acceleration, realised through
u1 = m_nom·(a + [0, 0, g]); drag and d1 are unknown to the controller). Backstepping:

1. z1 = xd − x, V1 = z1²/2. With the virtual velocity α = ẋd + c1·z1 and
   z2 = α − ẋ, ż1 = ẋd − ẋ = z2 − c1·z1, so V̇1 = −c1·z1² + z1·z2.
2. ż2 = ẍd + c1·ż1 − a. With V = V1 + z2²/2,
   V̇ = −c1·z1² + z2·(z1 + ẍd + c1·ż1 − a). Choosing

       a = ẍd + c1·(ẋd − ẋ) + z1 + c2·z2

   gives V̇ = −c1·z1² − c2·z2² < 0 (exponential stability of (z1, z2) = 0).

In error terms this is a PD with feedforward, a = ẍd + (1 + c1·c2)·e + (c1 + c2)·ė,
whose error poles are the roots of s² + (c1 + c2)·s + 1 + c1·c2. Default gains are the
tuned ones of ``controller_fmu/data/baseline_gains.json`` (``quadfmu tune-baselines``,
docs/experiments.md#baseline-tuning). The tuning starts from hand-picked placeholders
(``orchestrator.study.tune_baselines.PLACEHOLDERS``): c1 = c2 = 2 (x, y: poles
−2 ± i) and c1 = c2 = 3 (z: −3 ± i), the same bandwidths as the PID's placeholders. No
internal state.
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
GAIN_FIELDS = ("c1_x", "c1_y", "c1_z", "c2_x", "c2_y", "c2_z")
_DEFAULT_GAINS = load_baseline_gains("bs", GAIN_FIELDS)


@dataclass(frozen=True)
class PositionBSParams(NominalModel):
    """Gains and nominal model of the position backstepping law.

    The gain defaults are read from ``baseline_gains.json`` at import; ``m_nom``, ``g``
    and ``tilt_max`` come from :class:`NominalModel`.
    """

    c1_x: float = _DEFAULT_GAINS["c1_x"]
    c1_y: float = _DEFAULT_GAINS["c1_y"]
    c1_z: float = _DEFAULT_GAINS["c1_z"]
    c2_x: float = _DEFAULT_GAINS["c2_x"]
    c2_y: float = _DEFAULT_GAINS["c2_y"]
    c2_z: float = _DEFAULT_GAINS["c2_z"]

    def validate(self):
        """Gain signs, then the nominal model's rules."""
        check_positive(self, *axis_names("c1"), *axis_names("c2"))
        super().validate()


class PositionBSLaw(NominalPositionLaw):
    """Backstepping position law (stateless)."""

    def __init__(self, params: PositionBSParams):
        super().__init__(params)
        c1 = axis_triple(params, "c1")
        c2 = axis_triple(params, "c2")
        # a = ẍd + kp·z1 + kd·ė with kp = 1 + c1 c2, kd = c1 + c2 (same law, fewer flops)
        self.kp = tuple(1.0 + a * b for a, b in zip(c1, c2, strict=True))
        self.kd = tuple(a + b for a, b in zip(c1, c2, strict=True))

    def step(self, t, h, u):
        """Command from the inputs at t (no state to advance)."""
        xd, yd, zd, vxd, vyd, vzd, axd, ayd, azd, psid, _, _, x, y, z, vx, vy, vz = u
        kpx, kpy, kpz = self.kp
        kdx, kdy, kdz = self.kd
        return self.command(
            axd + kpx * (xd - x) + kdx * (vxd - vx),
            ayd + kpy * (yd - y) + kdy * (vyd - vy),
            azd + kpz * (zd - z) + kdz * (vzd - vz),
            psid,
        )


def make_law(params: dict) -> PositionBSLaw:
    """Backstepping law from an FMU parameter dict (law contract)."""
    return PositionBSLaw(params_from(PositionBSParams, params))

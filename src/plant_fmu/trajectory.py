"""Reference trajectories (docs/trajectories.md) with analytic first and second derivatives.

Time ``t`` is the FMU's (absolute) simulation time, s. ``omega = 2 pi / period``.
The shape is chosen by the integer parameter ``shape``:

0 circle (paper §4, default)::

    xd = cx + radius cos(omega t),  yd = cy + radius sin(omega t),
    zd = cz - z_amp cos(omega t),   psid = psi_c + psi_amp sin(omega t)

  With the defaults (radius 0.5 m, z_amp 2 m, cz 3 m, psi_amp 1 rad, period
  40 s, i.e. omega = pi/20) this is the paper's reference.
1 figure-of-eight (lemniscate of Gerono)::

    xd = cx + radius sin(omega t),  yd = cy + radius sin(omega t) cos(omega t),
    zd = cz,                        psid = psi_c + psi_amp sin(omega t)

2 upward spiral::

    xd = cx + radius cos(omega t),  yd = cy + radius sin(omega t),
    zd = cz + vz t,                 psid = psi_c + psi_amp sin(omega t)

3 hover: ``(cx, cy, cz)``, ``psid = psi_c``, all derivatives 0.
4 step: from ``(cx, cy, cz)`` to ``(x_end, y_end, z_end)`` by the quintic
  blend ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t - t_step) /
  t_blend`` clipped to [0, 1] (continuous position, velocity and
  acceleration); ``psid = psi_c``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import cos, sin

from fmu_base.params import Parameters, check_positive, invalid

SHAPES = {0: "circle", 1: "figure-of-eight", 2: "upward spiral", 3: "hover", 4: "step"}


@dataclass(frozen=True)
class TrajectoryParams(Parameters):
    """Trajectory parameters; defaults give the paper's circle.

    Parameters
    ----------
    shape : int
        0 circle, 1 figure-of-eight (Gerono), 2 upward spiral, 3 hover, 4 step.
    period : float
        Period of the circle, eight and spiral (and of psid), s (> 0); default 40
        (omega = pi/20 rad/s).
    radius : float
        Circle and spiral radius; half-width A of the eight, m (>= 0).
    z_amp : float
        Vertical amplitude of the circle, m: ``zd = cz - z_amp cos(omega t)``.
    cx, cy, cz : float
        Centre of the circle, eight and spiral (the spiral's start height is
        cz); the hover point; the step's start point, m.
    psi_amp : float
        Yaw amplitude of the circle, eight and spiral, rad.
    psi_c : float
        Yaw offset (all shapes; the constant yaw of hover and step), rad.
    vz : float
        Climb rate of the spiral, m/s.
    x_end, y_end, z_end : float
        End point of the step, m.
    t_step : float
        Time the step's blend starts, s.
    t_blend : float
        Duration of the step's blend, s (> 0).
    """

    shape: int = 0
    period: float = 40.0
    radius: float = 0.5
    z_amp: float = 2.0
    cx: float = 0.0
    cy: float = 0.0
    cz: float = 3.0
    psi_amp: float = 1.0
    psi_c: float = 0.0
    vz: float = 0.1
    x_end: float = 1.0
    y_end: float = 1.0
    z_end: float = 4.0
    t_step: float = 1.0
    t_blend: float = 2.0

    def validate(self):
        """Shape, period, blend and radius (coercion: :class:`fmu_base.params.Parameters`)."""
        if self.shape not in SHAPES:
            raise invalid("shape", self.shape, f"it must be one of {sorted(SHAPES)} ({SHAPES})")
        check_positive(self, "period", "t_blend")
        check_positive(self, "radius", allow_zero=True)


def quintic(tau: float):
    """The quintic blend ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its derivatives.

    ``tau`` is clipped to [0, 1]; ``s, s', s''`` vanish (``s = 1``) outside.

    Returns
    -------
    (s, ds_dtau, d2s_dtau2) : tuple of float
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    return (
        t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau)),
        30.0 * t2 * (1.0 + tau * (-2.0 + tau)),
        60.0 * tau * (1.0 + tau * (-3.0 + 2.0 * tau)),
    )


def evaluate(t: float, p: TrajectoryParams):
    """Reference at time ``t``.

    Parameters
    ----------
    t : float
        Time, s.
    p : TrajectoryParams

    Returns
    -------
    list of 12 float
        ``xd yd zd vxd vyd vzd axd ayd azd psid dpsid ddpsid`` (m, m/s, m/s^2,
        rad, rad/s, rad/s^2).
    """
    shape = p.shape
    if shape == 3:
        return [p.cx, p.cy, p.cz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, p.psi_c, 0.0, 0.0]
    if shape == 4:
        s, ds, dds = quintic((t - p.t_step) / p.t_blend)
        ds /= p.t_blend
        dds /= p.t_blend * p.t_blend
        dx, dy, dz = p.x_end - p.cx, p.y_end - p.cy, p.z_end - p.cz
        return [
            p.cx + dx * s, p.cy + dy * s, p.cz + dz * s,
            dx * ds, dy * ds, dz * ds,
            dx * dds, dy * dds, dz * dds,
            p.psi_c, 0.0, 0.0,
        ]  # fmt: skip
    w = 2.0 * math.pi / p.period
    w2 = w * w
    sn, cs = sin(w * t), cos(w * t)
    a = p.radius
    psi = (p.psi_c + p.psi_amp * sn, p.psi_amp * w * cs, -p.psi_amp * w2 * sn)
    if shape == 0:
        za = p.z_amp
        return [
            p.cx + a * cs, p.cy + a * sn, p.cz - za * cs,
            -a * w * sn, a * w * cs, za * w * sn,
            -a * w2 * cs, -a * w2 * sn, za * w2 * cs,
            *psi,
        ]  # fmt: skip
    if shape == 1:
        # y = a sin cos = (a/2) sin(2 w t)
        s2, c2 = sin(2.0 * w * t), cos(2.0 * w * t)
        return [
            p.cx + a * sn, p.cy + 0.5 * a * s2, p.cz,
            a * w * cs, a * w * c2, 0.0,
            -a * w2 * sn, -2.0 * a * w2 * s2, 0.0,
            *psi,
        ]  # fmt: skip
    # shape == 2: upward spiral
    return [
        p.cx + a * cs, p.cy + a * sn, p.cz + p.vz * t,
        -a * w * sn, a * w * cs, p.vz,
        -a * w2 * cs, -a * w2 * sn, 0.0,
        *psi,
    ]  # fmt: skip


class TrajectoryLaw:
    """The reference trajectory as a law (contract of :mod:`fmu_base.slave`); no inputs.

    Parameters
    ----------
    params : TrajectoryParams
    """

    INPUTS = ()
    OUTPUTS = (
        "xd", "yd", "zd", "vxd", "vyd", "vzd", "axd", "ayd", "azd", "psid", "dpsid", "ddpsid",
    )  # fmt: skip

    def __init__(self, params: TrajectoryParams):
        if not isinstance(params, TrajectoryParams):
            raise TypeError(f"params must be a TrajectoryParams, got {type(params).__name__}")
        self.params = params

    def initial_outputs(self, t0: float):
        """Reference at ``t0``, in :attr:`OUTPUTS` order."""
        return evaluate(t0, self.params)

    def step(self, t: float, h: float, u=()):
        """Reference at ``t + h`` (the trajectory has no inputs and no state)."""
        return evaluate(t + h, self.params)

    def get_state(self) -> dict:
        """The trajectory is stateless: an empty dict."""
        return {}

    def set_state(self, state: dict) -> None:
        """Nothing to restore (stateless)."""

"""PID baselines: the position PID with anti-windup and the paper's cascade attitude PID.

Both keep the law contract of :mod:`fmu_base.slave` and the timing of
docs/timing.md#controllers: ``step`` computes the command from the inputs and the
internal state at t, then advances the internal states over h by explicit Euler with
those inputs.

Position PID (docs/controllers.md#position-pid, the paper gives no gains)
    Per world axis i, with e = xd − x and ė = ẋd − ẋ,

        a_i = ẍd_i + kp_i·e_i + kd_i·ė_i + q_i,      q̇_i = ki_i·e_i,

    q_i = ki_i·∫e_i being the integral term in m/s² (stored as such, so that ``i_max``
    is an acceleration authority and ``ki = 0`` needs no special case). Then
    u1 = m_nom·(a + [0, 0, g]) and (T, φd, θd) by
    docs/controllers.md#thrust-and-angle-extraction.

    Anti-windup, two layers:

    * clamp: |q_i| ≤ i_max_i after every update;
    * conditional integration (clamping): q_i is frozen for this step when its axis is
      saturated and integrating would push further into the saturation, e_i·a_i > 0.
      The x and y axes are saturated when φd or θd was clipped to ``tilt_max``; the z
      axis when T was raised to T_min = 0.1·m_nom·g.

    Default gains are the tuned ones of ``controller_fmu/data/baseline_gains.json``
    (``quadfmu tune-baselines``, docs/experiments.md#baseline-tuning; see
    :func:`load_baseline_gains`). The tuning starts from hand-picked placeholders
    (``orchestrator.study.tune_baselines.PLACEHOLDERS``), which place the three
    closed-loop poles of each axis' error dynamics (s³ + kd s² + kp s + ki, the double
    integrator with the nominal model) at −ω: kd = 3ω, kp = 3ω², ki = ω³, with ω = 2
    rad/s for x, y (well below the attitude loop's ≈ 9 rad/s, as x, y act through the
    tilt) and ω = 3 rad/s for z (acts directly through T).

Attitude PID (paper §4, the comparison of Figs. 5–7)
    Angle loop (per axis, on the raw set-points φd, θd, ψd):
    ω_d = kp3·(x3d − x3), the ψ error wrapped to [−π, π]. Rate loop:
    e4 = ω_d − x4, M = kp4·e4 + kd4·de4/dt + ki4·∫e4. ω_d is used as a body-rate
    set-point (the small-angle reading of the paper's cascade).

    * Feedforward: none by default (``rate_ff = 0``), the paper's u_4. With
      ``rate_ff = 1`` the body rates of the Euler-rate set-point [0, 0, ψ̇d],
      W⁻¹(φ, θ)·[0, 0, ψ̇d] = ψ̇d·[−sθ, sφcθ, cφcθ] (measured φ, θ), are added to ω_d.
    * de4/dt: a filtered derivative N·s/(s + N) with ``deriv_N`` (default 100 rad/s, the
      Simulink PID block's default filter coefficient), realised as the state x_f with
      d = N·(e4 − x_f), ẋ_f = d (explicit Euler, needs h·N < 2), started at the first
      input (first derivative 0). ``deriv_N = 0`` selects the raw backward difference
      (e4(t_k) − e4(t_{k−1}))/h, 0 at the first step.
    * ∫e4: plain explicit Euler, no clamp (the paper's form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fmu_base.params import Parameters, check_flag, check_positive, params_from

from .common import (
    ATTITUDE_INPUTS,
    ATTITUDE_OUTPUTS,
    AXES_ATT,
    AXES_RATE,
    NominalModel,
    NominalPositionLaw,
    axis_names,
    axis_triple,
    load_baseline_gains,
)

TWO_PI = 2.0 * math.pi

#: the gain fields of the position PID in ``baseline_gains.json``
GAIN_FIELDS = (
    "kp_x", "kp_y", "kp_z", "kd_x", "kd_y", "kd_z", "ki_x", "ki_y", "ki_z",
    "i_max_x", "i_max_y", "i_max_z",
)  # fmt: skip
_DEFAULT_GAINS = load_baseline_gains("pid", GAIN_FIELDS)


@dataclass(frozen=True)
class PositionPIDParams(NominalModel):
    """Gains and nominal model of the position PID (see the module docstring).

    The gain defaults are read from ``baseline_gains.json`` at import; ``m_nom``,
    ``g`` and ``tilt_max`` come from :class:`NominalModel`.
    """

    kp_x: float = _DEFAULT_GAINS["kp_x"]
    kp_y: float = _DEFAULT_GAINS["kp_y"]
    kp_z: float = _DEFAULT_GAINS["kp_z"]
    kd_x: float = _DEFAULT_GAINS["kd_x"]
    kd_y: float = _DEFAULT_GAINS["kd_y"]
    kd_z: float = _DEFAULT_GAINS["kd_z"]
    ki_x: float = _DEFAULT_GAINS["ki_x"]
    ki_y: float = _DEFAULT_GAINS["ki_y"]
    ki_z: float = _DEFAULT_GAINS["ki_z"]
    i_max_x: float = _DEFAULT_GAINS["i_max_x"]
    i_max_y: float = _DEFAULT_GAINS["i_max_y"]
    i_max_z: float = _DEFAULT_GAINS["i_max_z"]

    def validate(self):
        """kp, kd > 0; ki, i_max >= 0; the nominal model's rules."""
        check_positive(self, *axis_names("kp"), *axis_names("kd"))
        check_positive(self, *axis_names("ki"), *axis_names("i_max"), allow_zero=True)
        super().validate()


class PositionPIDLaw(NominalPositionLaw):
    """Position PID with integrator clamp and conditional integration."""

    def __init__(self, params: PositionPIDParams):
        super().__init__(params)
        self.kp = axis_triple(params, "kp")
        self.kd = axis_triple(params, "kd")
        self.ki = axis_triple(params, "ki")
        self.i_max = axis_triple(params, "i_max")
        self.q = [0.0, 0.0, 0.0]

    def step(self, t, h, u):
        """Command from the inputs and integrator at t, then advance the integrator."""
        xd, yd, zd, vxd, vyd, vzd, axd, ayd, azd, psid, _, _, x, y, z, vx, vy, vz = u
        kpx, kpy, kpz = self.kp
        kdx, kdy, kdz = self.kd
        q = self.q
        ex, ey, ez = xd - x, yd - y, zd - z
        ax = axd + kpx * ex + kdx * (vxd - vx) + q[0]
        ay = ayd + kpy * ey + kdy * (vyd - vy) + q[1]
        az = azd + kpz * ez + kdz * (vzd - vz) + q[2]
        out = self.command(ax, ay, az, psid)
        T, phid, thetad = out
        tm = self.tilt_max
        sat_xy = phid >= tm or phid <= -tm or thetad >= tm or thetad <= -tm
        sat_z = T <= self.t_min
        ki, imax = self.ki, self.i_max
        if not (sat_xy and ex * ax > 0.0):
            q[0] = _clamp(q[0] + h * ki[0] * ex, imax[0])
        if not (sat_xy and ey * ay > 0.0):
            q[1] = _clamp(q[1] + h * ki[1] * ey, imax[1])
        if not (sat_z and ez * az > 0.0):
            q[2] = _clamp(q[2] + h * ki[2] * ez, imax[2])
        return out

    def get_state(self):
        return {"q": list(self.q)}

    def set_state(self, state):
        self.q = [float(v) for v in state["q"]]


def _clamp(v, lim):
    return lim if v > lim else -lim if v < -lim else v


@dataclass(frozen=True)
class AttitudePIDParams(Parameters):
    """Gains of the paper's cascade attitude PID (paper §4 defaults)."""

    kp3_phi: float = 7.5
    kp3_theta: float = 10.0
    kp3_psi: float = 3.8
    kp4_p: float = 0.21
    kp4_q: float = 0.14
    kp4_r: float = 0.82
    kd4_p: float = 0.01
    kd4_q: float = 0.0
    kd4_r: float = 0.0
    ki4_p: float = 0.002
    ki4_q: float = 0.002
    ki4_r: float = 0.02
    deriv_N: float = 100.0
    rate_ff: int = 0

    def validate(self):
        """kp3, kp4 > 0; kd4, ki4, deriv_N >= 0; rate_ff 0 or 1."""
        check_positive(self, *axis_names("kp3", AXES_ATT), *axis_names("kp4", AXES_RATE))
        check_positive(
            self,
            *axis_names("kd4", AXES_RATE),
            *axis_names("ki4", AXES_RATE),
            "deriv_N",
            allow_zero=True,
        )
        check_flag(self, "rate_ff")


class AttitudePIDLaw:
    """Cascade attitude PID: angle P loop → body-rate set-points → rate PID → torques."""

    INPUTS = ATTITUDE_INPUTS
    OUTPUTS = ATTITUDE_OUTPUTS

    def __init__(self, params: AttitudePIDParams):
        self.params = params
        self.kp3 = axis_triple(params, "kp3", AXES_ATT)
        self.kp4 = axis_triple(params, "kp4", AXES_RATE)
        self.kd4 = axis_triple(params, "kd4", AXES_RATE)
        self.ki4 = axis_triple(params, "ki4", AXES_RATE)
        self.N = float(params.deriv_N)
        self.ff = bool(params.rate_ff)
        self.integ = [0.0, 0.0, 0.0]
        self.xf = [0.0, 0.0, 0.0]  # filter state (N > 0) or previous e4 (N = 0)
        self.started = False

    def initial_outputs(self, t0):
        """No torque at t0 (docs/controllers.md#commands-at-t0)."""
        return (0.0, 0.0, 0.0)

    def step(self, t, h, u):
        """Torques from the inputs and states at t, then advance integrator and filter."""
        phid, thetad, psid, dpsid, _, phi, theta, psi, p, q, r = u
        k1, k2, k3 = self.kp3
        wp = k1 * (phid - phi)
        wq = k2 * (thetad - theta)
        wr = k3 * math.remainder(psid - psi, TWO_PI)
        if self.ff:
            ct = math.cos(theta)
            wp -= dpsid * math.sin(theta)
            wq += dpsid * math.sin(phi) * ct
            wr += dpsid * math.cos(phi) * ct
        e = (wp - p, wq - q, wr - r)
        xf = self.xf
        N = self.N
        if not self.started:
            xf[:] = e
            self.started = True
        if N > 0.0:
            if h * N >= 2.0:
                raise ValueError(
                    f"parameter deriv_N={N!r} is invalid for step h={h!r}: "
                    "the explicit-Euler derivative filter needs h*deriv_N < 2"
                )
            d = (N * (e[0] - xf[0]), N * (e[1] - xf[1]), N * (e[2] - xf[2]))
            xf[0] += h * d[0]
            xf[1] += h * d[1]
            xf[2] += h * d[2]
        else:
            d = ((e[0] - xf[0]) / h, (e[1] - xf[1]) / h, (e[2] - xf[2]) / h)
            xf[:] = e
        kp, kd, ki, ig = self.kp4, self.kd4, self.ki4, self.integ
        out = (
            kp[0] * e[0] + kd[0] * d[0] + ki[0] * ig[0],
            kp[1] * e[1] + kd[1] * d[1] + ki[1] * ig[1],
            kp[2] * e[2] + kd[2] * d[2] + ki[2] * ig[2],
        )
        ig[0] += h * e[0]
        ig[1] += h * e[1]
        ig[2] += h * e[2]
        return out

    def get_state(self):
        return {"integ": list(self.integ), "xf": list(self.xf), "started": self.started}

    def set_state(self, state):
        self.integ = [float(v) for v in state["integ"]]
        self.xf = [float(v) for v in state["xf"]]
        self.started = bool(state["started"])


def make_position_law(params: dict) -> PositionPIDLaw:
    """Position PID from an FMU parameter dict (law contract)."""
    return PositionPIDLaw(params_from(PositionPIDParams, params))


def make_attitude_law(params: dict) -> AttitudePIDLaw:
    """Attitude PID from an FMU parameter dict (law contract)."""
    return AttitudePIDLaw(params_from(AttitudePIDParams, params))

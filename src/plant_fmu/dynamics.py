"""Quadrotor rigid-body dynamics of An, Zhou & Wang (2024), eqs. (1)-(5), in our axes.

Model: docs/model.md (frames: docs/model.md#frames-and-conventions).

World frame W: x, y horizontal, z up. Body frame B: x forward, y left, z up along
the thrust. Euler angles ZYX, ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body to world.

State (12 floats) ``s = [x, y, z, u, v, w, phi, theta, psi, p, q, r]``::

    x1' = R x2
    x2' = f1(x2, x4) + ([0, 0, T] + R^T (Fd - D (x1' * |x1'|))) / m - R^T [0, 0, g] + d1(t)
    x3' = W(phi, theta) x4
    x4' = f2(x4) + J (g2 + Md) + d2

with ``d1(t) = amp * sin(d1_freq t + d1_phase)`` in body axes and ``d2`` constant.
``Fd`` (world frame, N) and ``Md`` (body frame, N.m) are the external disturbance
inputs, held over a step like the commands (docs/model.md#external-disturbance-inputs);
at 0 the step runs the same code as without them, so the record is bit-identical.

Actuation (docs/model.md#rotor-allocation-and-saturation): the commanded thrust and
torques become squared rotor speeds through the inverse of the allocation matrix ``A``
of eq. (4); each ``w_i^2`` is clipped to ``[0, w_max^2]`` and the plant applies what the
clipped speeds give. Rotor 1 sits at -x (rear), 2 at -y (right), 3 at +x (front), 4 at
+y (left); 1 and 3 spin counter-clockwise seen from above, 2 and 4 clockwise.

Plain Python floats throughout the hot path: for 3-vectors they are about ten
times faster than numpy arrays. :class:`QuadrotorPlantLaw` keeps the law
contract of :mod:`fmu_base.slave`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import cos, exp, sin, sqrt

import numpy as np

from fmu_base.errors import StepError
from fmu_base.params import Parameters, check_positive, invalid

#: Internal RK4 step bound used when ``n_substeps = 0`` (auto).
MAX_INTERNAL_STEP = 1e-3
#: |theta| at or beyond which a step fails (W(phi, theta) is singular at +-pi/2).
THETA_LIMIT = 1.4
#: |x|, |y| or |z| beyond which a step fails, in m.
POSITION_LIMIT = 1e3

STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
#: The plant's command inputs, then its external disturbance inputs (docs/ports.md):
#: world-frame force Fd, N, and body-frame torque Md, N.m; default 0.
COMMAND_INPUTS = ("T", "Mx", "My", "Mz")
DISTURBANCE_INPUTS = ("Fd_x", "Fd_y", "Fd_z", "Md_x", "Md_y", "Md_z")
#: Std of the measurement noise on the attitude in the paper's noisy case (Fig. 7: variance
#: 2.5e-5 rad^2), rad: the one source of this value for every experiment that turns the
#: noise on (the plant's own default ``noise_std`` is 0, off); docs/model.md, "Measurement
#: noise".
PAPER_NOISE_STD = 0.005


@dataclass(frozen=True)
class PlantParams(Parameters):
    """Plant parameters; defaults are the paper's scenario (Table 1, §4; docs/model.md#parameters).

    Parameters
    ----------
    m : float
        Mass, kg (> 0).
    b : float
        Thrust factor, N.s^2/rad^2 (> 0): rotor thrust ``b w^2``.
    k : float
        Drag (reactive torque) factor, N.m.s^2/rad^2 (> 0): rotor torque ``k w^2``.
    l : float
        Arm length, centre of gravity to rotor, m (> 0).
    Jx, Jy, Jz : float
        Principal moments of inertia, kg.m^2 (> 0).
    Dx, Dy, Dz : float
        Air drag coefficients, N.s^2/m^2 (>= 0), world axes: force ``-D v|v|``.
        The paper gives none; default 0.01 (docs/model.md#drag).
    w_max : float
        Maximum rotor speed, rad/s (> 0).
    g : float
        Gravitational acceleration, m/s^2 (>= 0).
    tau_motor : float
        First-order motor time constant, s (>= 0); 0 = rotor speeds follow the
        command instantly.
    n_substeps : int
        RK4 sub-steps per communication step (>= 0); 0 = auto, the fewest that
        keep the internal step <= 1 ms.
    x0, y0, z0 : float
        Initial world position, m (paper: 0.45, 0.05, 0.45).
    u0, v0, w0 : float
        Initial body velocity, m/s.
    phi0, theta0, psi0 : float
        Initial Euler angles, rad (paper: 0.1 each); ``|theta0| < 1.4``.
    p0, q0, r0 : float
        Initial body rates, rad/s.
    d1x_amp, d1y_amp, d1z_amp : float
        Amplitudes of the body-axis acceleration disturbance d1, m/s^2
        (paper: 0.01, 0.01, 0.03).
    d1_freq : float
        Angular frequency of d1, rad/s (paper: 0.5).
    d1_phase : float
        Phase of d1, rad (paper: 50).
    d2x, d2y, d2z : float
        Constant angular-acceleration disturbance d2, rad/s^2.
    noise_std : float
        Std of the Gaussian noise on the measured attitude, rad (>= 0; 0 = off, the
        default); the paper's noisy case is :data:`PAPER_NOISE_STD`.
    noise_std_rate : float
        Std of the Gaussian noise on the measured rates, rad/s (>= 0; 0 = off).
    seed : int
        Seed of the measurement-noise generator (0 <= seed < 2^31).
    """

    m: float = 1.5
    b: float = 1.105e-5
    k: float = 1.489e-7
    l: float = 0.225
    Jx: float = 1.745e-2
    Jy: float = 1.745e-2
    Jz: float = 3.175e-2
    Dx: float = 0.01
    Dy: float = 0.01
    Dz: float = 0.01
    w_max: float = 1000.0
    g: float = 9.81
    tau_motor: float = 0.0
    n_substeps: int = 0
    x0: float = 0.45
    y0: float = 0.05
    z0: float = 0.45
    u0: float = 0.0
    v0: float = 0.0
    w0: float = 0.0
    phi0: float = 0.1
    theta0: float = 0.1
    psi0: float = 0.1
    p0: float = 0.0
    q0: float = 0.0
    r0: float = 0.0
    d1x_amp: float = 0.01
    d1y_amp: float = 0.01
    d1z_amp: float = 0.03
    d1_freq: float = 0.5
    d1_phase: float = 50.0
    d2x: float = 0.0
    d2y: float = 0.0
    d2z: float = 0.0
    noise_std: float = 0.0
    noise_std_rate: float = 0.0
    seed: int = 0

    def validate(self):
        """Signs and ranges (coercion and finiteness: :class:`fmu_base.params.Parameters`)."""
        check_positive(self, "m", "b", "k", "l", "Jx", "Jy", "Jz", "w_max")
        check_positive(
            self, "Dx", "Dy", "Dz", "g", "tau_motor", "noise_std", "noise_std_rate",
            allow_zero=True,
        )  # fmt: skip
        if self.n_substeps < 0:
            raise invalid("n_substeps", self.n_substeps, "it must be >= 0 (0 = auto)")
        if not 0 <= self.seed < 2**31:
            raise invalid("seed", self.seed, "it must be an integer in [0, 2^31 - 1]")
        if abs(self.theta0) >= THETA_LIMIT:
            raise invalid("theta0", self.theta0, f"|theta0| must be < {THETA_LIMIT} rad")
        for n in ("x0", "y0", "z0"):
            if abs(getattr(self, n)) > POSITION_LIMIT:
                raise invalid(n, getattr(self, n), f"|{n}| must be <= {POSITION_LIMIT:g} m")

    def initial_state(self) -> list[float]:
        """The 12-state vector at t0, in :data:`STATE_NAMES` order."""
        return [
            self.x0, self.y0, self.z0, self.u0, self.v0, self.w0,
            self.phi0, self.theta0, self.psi0, self.p0, self.q0, self.r0,
        ]  # fmt: skip

    @property
    def hover_speed(self) -> float:
        """Rotor speed that carries the weight, ``sqrt(m g / (4 b))``, rad/s."""
        return sqrt(self.m * self.g / (4.0 * self.b))


# ---------------------------------------------------------------------------
# kinematics and actuation
# ---------------------------------------------------------------------------


def rotation(phi: float, theta: float, psi: float):
    """Body-to-world rotation ``R = Rz(psi) Ry(theta) Rx(phi)``
    (docs/model.md#euler-angles-and-rotation-matrix).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw, rad.

    Returns
    -------
    tuple of tuple of float
        R as three rows of three floats.
    """
    sf, cf = sin(phi), cos(phi)
    st, ct = sin(theta), cos(theta)
    ss, cs = sin(psi), cos(psi)
    return (
        (ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss),
        (ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs),
        (-st, sf * ct, cf * ct),
    )


def allocation_matrix(p: PlantParams):
    """The allocation matrix ``A`` of eq. (4): ``[T, Mx, My, Mz] = A [w1^2 .. w4^2]``.

    Returns
    -------
    tuple of tuple of float
        A as four rows of four floats.
    """
    b, k, lb = p.b, p.k, p.l * p.b
    return ((b, b, b, b), (0.0, -lb, 0.0, lb), (lb, 0.0, -lb, 0.0), (-k, k, -k, k))


def forward(w2, p: PlantParams):
    """Thrust and torques ``A w^2`` of squared rotor speeds.

    Parameters
    ----------
    w2 : sequence of 4 float
        Squared rotor speeds, rad^2/s^2.
    p : PlantParams

    Returns
    -------
    (T, Mx, My, Mz) : tuple of float
    """
    a, b2, c, d = w2
    lb = p.l * p.b
    return (p.b * (a + b2 + c + d), lb * (d - b2), lb * (a - c), p.k * (b2 + d - a - c))


def allocate(T: float, Mx: float, My: float, Mz: float, p: PlantParams):
    """Invert the allocation, clip each ``w_i^2`` to ``[0, w_max^2]``
    (docs/model.md#rotor-allocation-and-saturation).

    Parameters
    ----------
    T : float
        Commanded thrust, N.
    Mx, My, Mz : float
        Commanded body torques, N.m.
    p : PlantParams

    Returns
    -------
    w2 : tuple of 4 float
        Clipped squared rotor speeds, rad^2/s^2.
    T_act, Mx_act, My_act, Mz_act : float
        Thrust and torques the clipped speeds give.
    saturated : bool
        True when any ``w_i^2`` was clipped.
    """
    c = _alloc_consts(p)
    w2, sat = _allocate(T, Mx, My, Mz, c)
    return (w2, *forward(w2, p), sat)


def _alloc_consts(p: PlantParams):
    return (
        0.25 / p.b,
        0.25 / p.k,
        0.5 / (p.l * p.b),
        p.w_max * p.w_max,
    )


def _allocate(T, Mx, My, Mz, c):
    i4b, i4k, i2lb, w2max = c
    t = T * i4b
    z = Mz * i4k
    x = Mx * i2lb
    y = My * i2lb
    w2 = [t - z + y, t + z - x, t - z - y, t + z + x]
    sat = False
    for i in range(4):
        v = w2[i]
        if v < 0.0:
            w2[i] = 0.0
            sat = True
        elif v > w2max:
            w2[i] = w2max
            sat = True
    return tuple(w2), sat


# ---------------------------------------------------------------------------
# equations of motion
# ---------------------------------------------------------------------------


def _rhs_consts(p: PlantParams):
    """Constants of the right-hand side, in the order :func:`_rhs` unpacks them."""
    return (
        1.0 / p.m,
        p.Dx,
        p.Dy,
        p.Dz,
        p.g,
        (p.Jy - p.Jz) / p.Jx,
        (p.Jz - p.Jx) / p.Jy,
        (p.Jx - p.Jy) / p.Jz,
        1.0 / p.Jx,
        1.0 / p.Jy,
        1.0 / p.Jz,
        p.d2x,
        p.d2y,
        p.d2z,
    )


def _rhs(s, T, Mx, My, Mz, d1x, d1y, d1z, c, _abs=abs):
    """Right-hand side (docs/model.md#plant-dynamics); hot path: plain floats, all inlined."""
    _, _, _, u, v, w, phi, th, psi, p, q, r = s
    inv_m, Dx, Dy, Dz, g, ax, ay, az, iJx, iJy, iJz, d2x, d2y, d2z = c
    sf = sin(phi)
    cf = cos(phi)
    st = sin(th)
    ct = cos(th)
    ss = sin(psi)
    cs = cos(psi)
    sfst = sf * st
    cfst = cf * st
    r00 = ct * cs
    r01 = sfst * cs - cf * ss
    r02 = cfst * cs + sf * ss
    r10 = ct * ss
    r11 = sfst * ss + cf * cs
    r12 = cfst * ss - sf * cs
    r21 = sf * ct
    r22 = cf * ct
    # world velocity x1' = R x2 (r20 = -st)
    xd = r00 * u + r01 * v + r02 * w
    yd = r10 * u + r11 * v + r12 * w
    zd = r21 * v + r22 * w - st * u
    # drag D (x1' * |x1'|) in world axes, divided by m
    fx = inv_m * Dx * xd * _abs(xd)
    fy = inv_m * Dy * yd * _abs(yd)
    fz = inv_m * Dz * zd * _abs(zd)
    sq = sf * q + cf * r
    return (
        xd,
        yd,
        zd,
        # f1 - R^T drag/m - R^T [0,0,g] + d1 (+ T/m on body z)
        r * v - q * w - (r00 * fx + r10 * fy - st * fz) + g * st + d1x,
        p * w - r * u - (r01 * fx + r11 * fy + r21 * fz) - g * r21 + d1y,
        q * u - p * v + inv_m * T - (r02 * fx + r12 * fy + r22 * fz) - g * r22 + d1z,
        # W(phi, theta) x4
        p + sq * st / ct,
        cf * q - sf * r,
        sq / ct,
        # f2 + J M + d2
        ax * q * r + iJx * Mx + d2x,
        ay * p * r + iJy * My + d2y,
        az * p * q + iJz * Mz + d2z,
    )


def _rhs_ext(s, T, Mx, My, Mz, d1x, d1y, d1z, c, _abs=abs):
    """:func:`_rhs` with the external disturbance inputs
    (docs/model.md#external-disturbance-inputs).

    ``c`` is :func:`_ext_consts`: the constants of :func:`_rhs` with ``d2`` raised by
    ``J^-1 Md``, then the world force per mass ``Fd / m``. The world force enters like the
    drag, rotated into body axes by ``R^T``. A separate function, so that the plain
    right-hand side (all inputs at 0) keeps its exact floating-point operations.
    """
    _, _, _, u, v, w, phi, th, psi, p, q, r = s
    inv_m, Dx, Dy, Dz, g, ax, ay, az, iJx, iJy, iJz, d2x, d2y, d2z, ex, ey, ez = c
    sf = sin(phi)
    cf = cos(phi)
    st = sin(th)
    ct = cos(th)
    ss = sin(psi)
    cs = cos(psi)
    sfst = sf * st
    cfst = cf * st
    r00 = ct * cs
    r01 = sfst * cs - cf * ss
    r02 = cfst * cs + sf * ss
    r10 = ct * ss
    r11 = sfst * ss + cf * cs
    r12 = cfst * ss - sf * cs
    r21 = sf * ct
    r22 = cf * ct
    xd = r00 * u + r01 * v + r02 * w
    yd = r10 * u + r11 * v + r12 * w
    zd = r21 * v + r22 * w - st * u
    # (drag - Fd) / m in world axes
    fx = inv_m * Dx * xd * _abs(xd) - ex
    fy = inv_m * Dy * yd * _abs(yd) - ey
    fz = inv_m * Dz * zd * _abs(zd) - ez
    sq = sf * q + cf * r
    return (
        xd,
        yd,
        zd,
        r * v - q * w - (r00 * fx + r10 * fy - st * fz) + g * st + d1x,
        p * w - r * u - (r01 * fx + r11 * fy + r21 * fz) - g * r21 + d1y,
        q * u - p * v + inv_m * T - (r02 * fx + r12 * fy + r22 * fz) - g * r22 + d1z,
        p + sq * st / ct,
        cf * q - sf * r,
        sq / ct,
        ax * q * r + iJx * Mx + d2x,
        ay * p * r + iJy * My + d2y,
        az * p * q + iJz * Mz + d2z,
    )


def _ext_consts(c, dist):
    """Constants of :func:`_rhs_ext` from those of :func:`_rhs` and ``dist = (Fd, Md)``.

    Parameters
    ----------
    c : tuple
        :func:`_rhs_consts`.
    dist : sequence of 6 float
        ``(Fd_x, Fd_y, Fd_z, Md_x, Md_y, Md_z)``, N (world) and N.m (body).
    """
    inv_m, iJx, iJy, iJz = c[0], c[8], c[9], c[10]
    fdx, fdy, fdz, mdx, mdy, mdz = dist
    return (
        *c[:11],
        c[11] + iJx * mdx,
        c[12] + iJy * mdy,
        c[13] + iJz * mdz,
        inv_m * fdx,
        inv_m * fdy,
        inv_m * fdz,
    )


def disturbance_d1(t: float, p: PlantParams):
    """Body-axis disturbance ``d1(t) = amp sin(d1_freq t + d1_phase)``, m/s^2."""
    sn = sin(p.d1_freq * t + p.d1_phase)
    return (p.d1x_amp * sn, p.d1y_amp * sn, p.d1z_amp * sn)


def derivatives(t: float, x, u_act, p: PlantParams, dist=None):
    """State derivative (docs/model.md#plant-dynamics).

    Parameters
    ----------
    t : float
        Time, s (enters through d1).
    x : sequence of 12 float
        State ``[x, y, z, u, v, w, phi, theta, psi, p, q, r]``.
    u_act : sequence of 4 float
        Applied ``(T, Mx, My, Mz)``, N and N.m (after allocation and clipping).
    p : PlantParams
    dist : sequence of 6 float, optional
        External disturbance ``(Fd_x, Fd_y, Fd_z, Md_x, Md_y, Md_z)``: world-frame force,
        N, and body-frame torque, N.m (default: none).

    Returns
    -------
    tuple of 12 float
        The state derivative.
    """
    d1x, d1y, d1z = disturbance_d1(t, p)
    T, Mx, My, Mz = u_act
    if dist is None:
        return _rhs(tuple(x), T, Mx, My, Mz, d1x, d1y, d1z, _rhs_consts(p))
    c = _ext_consts(_rhs_consts(p), _check_dist(dist))
    return _rhs_ext(tuple(x), T, Mx, My, Mz, d1x, d1y, d1z, c)


def _check_dist(dist):
    dist = tuple(float(v) for v in dist)
    if len(dist) != len(DISTURBANCE_INPUTS):
        raise ValueError(f"dist needs {len(DISTURBANCE_INPUTS)} values "
                         f"{DISTURBANCE_INPUTS}, got {len(dist)}")
    return dist


def rk4_step(t: float, x, u_act, h: float, p: PlantParams, dist=None):
    """One classical RK4 step of length ``h`` with ``u_act`` (and ``dist``) held.

    ``dist``: as in :func:`derivatives`.

    Returns
    -------
    tuple of 12 float
        The state at ``t + h``.
    """
    c = _rhs_consts(p)
    amp = (p.d1x_amp, p.d1y_amp, p.d1z_amp, p.d1_freq, p.d1_phase)
    if dist is None:
        return tuple(_rk4(list(x), t, h, 1, tuple(u_act), amp, c, None, None))
    c = _ext_consts(c, _check_dist(dist))
    return tuple(_rk4(list(x), t, h, 1, tuple(u_act), amp, c, None, None, _rhs_ext))


def _rk4(s, t, hs, n, u, amp, c, motor, check, _rhs=_rhs):
    """``n`` RK4 sub-steps of length ``hs`` from ``s`` at ``t``; returns the new state.

    ``u`` is the held ``(T, Mx, My, Mz)`` or, when ``motor`` is given, ignored:
    ``motor(k)`` then gives the applied ``(T, Mx, My, Mz)`` at ``t + k hs / 2``.
    ``check(s, t)`` (optional) validates the state after every sub-step. ``_rhs`` is
    the right-hand side (:func:`_rhs_ext` with external disturbances, ``c`` to match).
    """
    ax, ay, az, fr, ph = amp
    d1_on = ax != 0.0 or ay != 0.0 or az != 0.0
    hh = 0.5 * hs
    h6 = hs / 6.0
    d0 = d1 = d2 = (0.0, 0.0, 0.0)
    uA = uB = uC = u
    if d1_on:
        sn = sin(fr * t + ph)
        d0 = (ax * sn, ay * sn, az * sn)
    t0 = t
    try:  # free unless raised: a stage that overflows (sin(inf)) is a diverged state
        for j in range(n):
            t0 = t + j * hs
            if d1_on:
                sn = sin(fr * (t0 + hh) + ph)
                d1 = (ax * sn, ay * sn, az * sn)
                sn = sin(fr * (t0 + hs) + ph)
                d2 = (ax * sn, ay * sn, az * sn)
            if motor is not None:
                uA, uB, uC = motor(2 * j), motor(2 * j + 1), motor(2 * j + 2)
            k1 = _rhs(s, *uA, *d0, c)
            k2 = _rhs([a + hh * b for a, b in zip(s, k1, strict=True)], *uB, *d1, c)
            k3 = _rhs([a + hh * b for a, b in zip(s, k2, strict=True)], *uB, *d1, c)
            k4 = _rhs([a + hs * b for a, b in zip(s, k3, strict=True)], *uC, *d2, c)
            s = [
                a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
            ]
            if check is not None:
                check(s, t0 + hs)
            d0 = d2
    except (ValueError, OverflowError) as exc:
        raise StepError(f"state diverged in the RK4 sub-step from t={t0:.6g} s: a stage "
                        f"is not finite ({exc})") from None
    return s


def check_state(s, t: float) -> None:
    """Raise :class:`StepError` for a non-finite state, ``|theta| >= 1.4`` or a far position.

    Parameters
    ----------
    s : sequence of 12 float
        State.
    t : float
        Time of the state, s (for the message).
    """
    tot = sum(s)
    if tot - tot != 0.0:  # NaN or inf somewhere
        for name, v in zip(STATE_NAMES, s, strict=True):
            if not math.isfinite(v):
                raise StepError(f"state {name}={v!r} is not finite at t={t:.6g} s")
        raise StepError(f"state is not finite at t={t:.6g} s (overflow of the state sum)")
    th = s[7]
    if th >= THETA_LIMIT or th <= -THETA_LIMIT:
        raise StepError(
            f"state theta={th:.6g} rad reached |theta| >= {THETA_LIMIT} rad at t={t:.6g} s "
            "(the Euler kinematics are singular at +-pi/2)"
        )
    for i in range(3):
        v = s[i]
        if v > POSITION_LIMIT or v < -POSITION_LIMIT:
            raise StepError(
                f"state {STATE_NAMES[i]}={v:.6g} m left |{STATE_NAMES[i]}| <= "
                f"{POSITION_LIMIT:g} m at t={t:.6g} s"
            )


# ---------------------------------------------------------------------------
# the law
# ---------------------------------------------------------------------------


class QuadrotorPlantLaw:
    """The quadrotor plant as a pure-Python law (contract of :mod:`fmu_base.slave`).

    Inputs ``(T, Mx, My, Mz, Fd_x, Fd_y, Fd_z, Md_x, Md_y, Md_z)`` (:data:`COMMAND_INPUTS`
    then :data:`DISTURBANCE_INPUTS`; a caller may pass only the first four, the
    disturbances are then 0) are held over a communication step ``[t, t+h)``;
    the step integrates with classical RK4 in ``n_substeps`` equal sub-steps
    (auto: the fewest with sub-step <= 1 ms). After the step the state outputs
    are values at ``t + h`` and the interval outputs (``w1..w4``, ``*_act``,
    ``saturated``) describe ``[t, t+h)``.

    Without motor lag (``tau_motor = 0``) ``w_i`` is the clipped commanded rotor
    speed and ``*_act`` are the thrust and torques those speeds give, constant
    over the step. With motor lag the rotor speeds are states following
    ``w_i' = (w_cmd_i - w_i) / tau_motor``, solved exactly (the command is
    held), starting at the hover speed ``sqrt(m g / (4 b))`` (clipped to
    ``w_max``); RK4 samples the applied force at its stage times, ``*_act`` are
    then the exact time averages of the applied thrust and torques over the
    step, and ``w_i`` the RMS rotor speed over the step (``T_act = b sum w_i^2``
    holds in both modes). ``saturated`` is 1.0 when any commanded ``w_i^2`` was
    clipped.

    Measured outputs (``*_m``) are the true attitude and rates plus zero-mean
    Gaussian noise (std ``noise_std``, ``noise_std_rate``), six standard
    normals drawn once per step (and once for the initial outputs) from
    ``numpy.random.default_rng(seed)``; no draw when both std are 0.

    Parameters
    ----------
    params : PlantParams
    """

    INPUTS = COMMAND_INPUTS + DISTURBANCE_INPUTS
    OUTPUTS = (
        "x", "y", "z", "vx", "vy", "vz", "u", "v", "w",
        "phi", "theta", "psi", "p", "q", "r",
        "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m",
        "w1", "w2", "w3", "w4", "T_act", "Mx_act", "My_act", "Mz_act", "saturated",
    )  # fmt: skip

    def __init__(self, params: PlantParams):
        if not isinstance(params, PlantParams):
            raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
        p = params
        self.params = p
        self._c = _rhs_consts(p)
        self._ac = _alloc_consts(p)
        self._amp = (p.d1x_amp, p.d1y_amp, p.d1z_amp, p.d1_freq, p.d1_phase)
        self._lb = p.l * p.b
        self._noise = p.noise_std > 0.0 or p.noise_std_rate > 0.0
        self._rng = np.random.default_rng(p.seed)
        self._s = p.initial_state()
        hover = min(p.hover_speed, p.w_max)
        self._wr = [hover] * 4  # rotor speeds (states only with motor lag)
        self._n_cache = (None, 1)

    # -- helpers ----------------------------------------------------------
    def _n_substeps(self, h):
        n = self.params.n_substeps
        if n > 0:
            return n
        hc, nc = self._n_cache
        if h == hc:
            return nc
        n = max(1, math.ceil(h / MAX_INTERNAL_STEP - 1e-12))
        self._n_cache = (h, n)
        return n

    def _draw(self):
        if not self._noise:
            return (0.0,) * 6
        z = self._rng.standard_normal(6).tolist()
        a, r = self.params.noise_std, self.params.noise_std_rate
        return (a * z[0], a * z[1], a * z[2], r * z[3], r * z[4], r * z[5])

    def _outputs(self, s, w, act, sat):
        x, y, z, u, v, ww, phi, th, psi, p, q, r = s
        R = rotation(phi, th, psi)
        n = self._draw()
        return [
            x, y, z,
            R[0][0] * u + R[0][1] * v + R[0][2] * ww,
            R[1][0] * u + R[1][1] * v + R[1][2] * ww,
            R[2][0] * u + R[2][1] * v + R[2][2] * ww,
            u, v, ww, phi, th, psi, p, q, r,
            phi + n[0], th + n[1], psi + n[2], p + n[3], q + n[4], r + n[5],
            w[0], w[1], w[2], w[3], act[0], act[1], act[2], act[3], 1.0 if sat else 0.0,
        ]  # fmt: skip

    def _forward(self, w2):
        a, b2, c, d = w2
        lb = self._lb
        p = self.params
        return (p.b * (a + b2 + c + d), lb * (d - b2), lb * (a - c), p.k * (b2 + d - a - c))

    # -- law contract ------------------------------------------------------
    def initial_outputs(self, t0: float):
        """Outputs at ``t0``; interval outputs show the rotors at hover (T = m g, M = 0).

        Returns
        -------
        list of float
            In :attr:`OUTPUTS` order.
        """
        p = self.params
        if p.tau_motor > 0.0:
            w2 = tuple(w * w for w in self._wr)
            sat = p.hover_speed > p.w_max
        else:
            w2, sat = _allocate(p.m * p.g, 0.0, 0.0, 0.0, self._ac)
        w = tuple(sqrt(v) for v in w2)
        return self._outputs(self._s, w, self._forward(w2), sat)

    def step(self, t: float, h: float, u):
        """Advance from ``t`` to ``t + h`` with the inputs ``u`` (:attr:`INPUTS`) held.

        ``u`` may stop after ``Mz``: the external disturbances are then 0. With all six
        at 0 the step runs exactly the arithmetic of a plant without them.

        Returns
        -------
        list of float
            Outputs after the step, in :attr:`OUTPUTS` order.

        Raises
        ------
        StepError
            For ``h <= 0``, or a state that becomes non-finite, reaches
            ``|theta| >= 1.4`` rad or leaves ``|x|, |y|, |z| <= 1e3`` m. The
            state is then left as it was before the step.
        """
        if not h > 0.0:
            raise StepError(f"step size h={h!r} must be > 0")
        T, Mx, My, Mz = u[0], u[1], u[2], u[3]
        c, rhs = self._c, _rhs
        if len(u) > 4 and (u[4] != 0.0 or u[5] != 0.0 or u[6] != 0.0
                           or u[7] != 0.0 or u[8] != 0.0 or u[9] != 0.0):
            c, rhs = _ext_consts(c, u[4:10]), _rhs_ext
        n = self._n_substeps(h)
        hs = h / n
        w2, sat = _allocate(T, Mx, My, Mz, self._ac)
        tm = self.params.tau_motor
        if tm <= 0.0:
            act = self._forward(w2)
            s = _rk4(self._s, t, hs, n, act, self._amp, c, None, check_state, rhs)
            w = (sqrt(w2[0]), sqrt(w2[1]), sqrt(w2[2]), sqrt(w2[3]))
            wr = self._wr
        else:
            s, w, act, wr = self._step_motor(t, h, hs, n, w2, tm, c, rhs)
        self._s = s
        self._wr = wr
        return self._outputs(s, w, act, sat)

    def _step_motor(self, t, h, hs, n, w2, tm, c, rhs):
        """Step with first-order motor lag, solved exactly for the held command."""
        cmd = [sqrt(v) for v in w2]
        dev = [wi - ci for wi, ci in zip(self._wr, cmd, strict=True)]
        fwd = self._forward

        def motor(kk):
            e = exp(-kk * 0.5 * hs / tm)
            return fwd([(ci + di * e) ** 2 for ci, di in zip(cmd, dev, strict=True)])

        s = _rk4(self._s, t, hs, n, None, self._amp, c, motor, check_state, rhs)
        E = exp(-h / tm)
        a1 = 2.0 * tm / h * (1.0 - E)
        a2 = 0.5 * tm / h * (1.0 - E * E)
        mean_w2 = [ci * ci + a1 * ci * di + a2 * di * di for ci, di in zip(cmd, dev, strict=True)]
        w = tuple(sqrt(max(v, 0.0)) for v in mean_w2)
        wr = [ci + di * E for ci, di in zip(cmd, dev, strict=True)]
        return s, w, fwd(mean_w2), wr

    def get_state(self) -> dict:
        """JSON-serialisable state: the 12 states, rotor speeds and the noise generator."""
        return {
            "s": list(self._s),
            "wr": list(self._wr),
            "rng": _jsonable(self._rng.bit_generator.state),
        }

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`; the noise then replays identically."""
        s = [float(v) for v in state["s"]]
        wr = [float(v) for v in state["wr"]]
        if len(s) != 12 or len(wr) != 4:
            raise ValueError(f"plant state needs 12 states and 4 rotor speeds, got {state!r}")
        self._s = s
        self._wr = wr
        self._rng.bit_generator.state = state["rng"]


def _jsonable(obj):
    """Deep copy of a bit-generator state as plain dicts, ints and strings."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    return obj

"""Pieces shared by the control laws: saturation, sign, thrust/attitude extraction.

Plain floats on purpose: for 3-vectors they beat numpy by an order of
magnitude per call.
"""

from __future__ import annotations

import math
from dataclasses import fields

G_DEFAULT = 9.81


def sat_l(e: float, limit: float) -> float:
    """The paper's sat_L: e clipped to [-limit, limit]."""
    if e > limit:
        return limit
    if e < -limit:
        return -limit
    return e


def h_gate(e: float, limit: float) -> float:
    """Eq. (6): 1 inside the constraint |e| < limit, else 0."""
    return 1.0 if abs(e) < limit else 0.0


def sign(x: float) -> float:
    """sign with sign(0) = 0 (a float; works for numpy scalars too)."""
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


def clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def thrust_and_angles(u1x, u1y, u1z, psid, t_min, tilt_max):
    """Thrust and desired roll/pitch from the world-frame force u1 (SPEC §4).

    T = max(|u1|, t_min); phid = asin(clip((u1x sin psid - u1y cos psid)/T, -1, 1));
    thetad = atan2(u1x cos psid + u1y sin psid, u1z); both tilts clipped to
    [-tilt_max, tilt_max], T kept when a tilt is clipped.

    Returns
    -------
    (T, phid, thetad) : tuple of float
    """
    T = math.sqrt(u1x * u1x + u1y * u1y + u1z * u1z)
    if T < t_min:
        T = t_min
    s, c = math.sin(psid), math.cos(psid)
    phid = math.asin(clip((u1x * s - u1y * c) / T, -1.0, 1.0))
    thetad = math.atan2(u1x * c + u1y * s, u1z)
    return T, clip(phid, -tilt_max, tilt_max), clip(thetad, -tilt_max, tilt_max)


def check_positive(obj, *names, allow_zero=False):
    """Validate dataclass fields; the message names the parameter, its value and the rule."""
    for n in names:
        v = getattr(obj, n)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if not (isinstance(x, (int, float)) and math.isfinite(x)) or (
                x < 0 if allow_zero else x <= 0
            ):
                rule = ">= 0" if allow_zero else "> 0"
                raise ValueError(f"parameter {n}={v!r} is invalid: it must be finite and {rule}")


def check_finite(obj):
    """Every float field (and tuple of floats) of a dataclass must be finite."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if isinstance(x, float) and not math.isfinite(x):
                raise ValueError(f"parameter {f.name}={v!r} is invalid: it must be finite")


# ---------------------------------------------------------------------------
# Shared by the position and attitude laws (baselines and proposed alike).
# ---------------------------------------------------------------------------

#: SPEC §9 port orders: every position controller reads these inputs ...
POSITION_INPUTS = (
    "xd", "yd", "zd", "vxd", "vyd", "vzd", "axd", "ayd", "azd", "psid", "dpsid", "ddpsid",
    "x", "y", "z", "vx", "vy", "vz",
)  # fmt: skip
#: ... and writes these outputs.
POSITION_OUTPUTS = ("T", "phid", "thetad")
#: Every attitude controller reads these inputs (measured attitude and rates) ...
ATTITUDE_INPUTS = (
    "phid", "thetad", "psid", "dpsid", "ddpsid", "phi", "theta", "psi", "p", "q", "r",
)  # fmt: skip
#: ... and writes these outputs.
ATTITUDE_OUTPUTS = ("Mx", "My", "Mz")

#: Unit and description of every SPEC §9 controller port, for the FMU declarations.
PORT_DOC = {
    "xd": ("m", "desired world x position"),
    "yd": ("m", "desired world y position"),
    "zd": ("m", "desired world z position (altitude, z up)"),
    "vxd": ("m/s", "desired world x velocity"),
    "vyd": ("m/s", "desired world y velocity"),
    "vzd": ("m/s", "desired world z velocity"),
    "axd": ("m/s2", "desired world x acceleration"),
    "ayd": ("m/s2", "desired world y acceleration"),
    "azd": ("m/s2", "desired world z acceleration"),
    "psid": ("rad", "desired yaw angle"),
    "dpsid": ("rad/s", "desired yaw rate (time derivative of psid)"),
    "ddpsid": ("rad/s2", "desired yaw acceleration (second derivative of psid)"),
    "x": ("m", "world x position of the vehicle"),
    "y": ("m", "world y position of the vehicle"),
    "z": ("m", "world z position of the vehicle (altitude, z up)"),
    "vx": ("m/s", "world x velocity of the vehicle"),
    "vy": ("m/s", "world y velocity of the vehicle"),
    "vz": ("m/s", "world z velocity of the vehicle"),
    "T": ("N", "collective thrust command, held over the step"),
    "phid": ("rad", "desired roll angle, held over the step"),
    "thetad": ("rad", "desired pitch angle, held over the step"),
    "phi": ("rad", "measured roll angle"),
    "theta": ("rad", "measured pitch angle"),
    "psi": ("rad", "measured yaw angle"),
    "p": ("rad/s", "measured body roll rate"),
    "q": ("rad/s", "measured body pitch rate"),
    "r": ("rad/s", "measured body yaw rate"),
    "Mx": ("N.m", "roll torque command (body x), held over the step"),
    "My": ("N.m", "pitch torque command (body y), held over the step"),
    "Mz": ("N.m", "yaw torque command (body z), held over the step"),
}

AXES_XYZ = ("x", "y", "z")
AXES_ATT = ("phi", "theta", "psi")
AXES_RATE = ("p", "q", "r")


def port_vars(names, interval=False):
    """FMU declarations (:class:`fmu_base.ports.Var`) of SPEC §9 ports, in ``names`` order.

    Parameters
    ----------
    names : sequence of str
        Port names, keys of :data:`PORT_DOC`.
    interval : bool
        True for commands held over [t_k, t_{k+1}) (SPEC §7).
    """
    from fmu_base.ports import R

    return tuple(R(n, *PORT_DOC[n], interval=interval) for n in names)


def param_var(cls, name, unit, description):
    """Declare the dataclass field ``cls.name`` as an FMU parameter; the start is its default.

    Integer fields become FMI Integers. Keeping the default in the dataclass only means no
    value is spelled twice.
    """
    from fmu_base.ports import I, R

    default = {f.name: f.default for f in fields(cls)}[name]
    if isinstance(default, int) and not isinstance(default, bool):
        return I(name, description, default, unit)
    return R(name, unit, description, float(default))


def axis_param_vars(cls, prefix, unit, description, axes=AXES_XYZ):
    """Declare the per-axis fields ``prefix_<axis>`` of ``cls`` as FMU parameters.

    ``description`` may contain ``{axis}``, replaced by the axis name.
    """
    return tuple(param_var(cls, f"{prefix}_{a}", unit, description.format(axis=a)) for a in axes)


def axis_triple(obj, prefix, axes=AXES_XYZ):
    """The per-axis fields ``prefix_<axis>`` of a parameter dataclass as a float tuple."""
    return tuple(float(getattr(obj, f"{prefix}_{a}")) for a in axes)


def axis_names(prefix, axes=AXES_XYZ):
    """Field names ``prefix_<axis>``, for validation calls."""
    return tuple(f"{prefix}_{a}" for a in axes)


def params_from(cls, params):
    """Build the parameter dataclass ``cls`` from an FMU parameter dict.

    Raises
    ------
    ValueError
        naming any parameter ``cls`` does not know.
    """
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for {cls.__name__}: "
            f"the known ones are {', '.join(sorted(known))}"
        )
    return cls(**params)


def check_nominal(obj):
    """Validate the fields every position controller has: ``m_nom``, ``g``, ``tilt_max``."""
    check_positive(obj, "m_nom", "g", "tilt_max")
    if not obj.tilt_max < 0.5 * math.pi:
        raise ValueError(f"parameter tilt_max={obj.tilt_max!r} is invalid: it must be < pi/2 rad")


def check_flag(obj, *names):
    """Integer 0/1 switches: the message names the parameter, its value and the rule."""
    for n in names:
        v = getattr(obj, n)
        if v not in (0, 1):
            raise ValueError(f"parameter {n}={v!r} is invalid: it must be the integer 0 or 1")


def accel_to_command(ax, ay, az, psid, m_nom, g, t_min, tilt_max):
    """(T, φd, θd) for a desired world acceleration ``a``, gravity fed forward (SPEC §4).

    u1 = m_nom·(a + [0, 0, g]), then :func:`thrust_and_angles`.
    """
    return thrust_and_angles(m_nom * ax, m_nom * ay, m_nom * (az + g), psid, t_min, tilt_max)


class NominalPositionLaw:
    """Base of the position baselines: a desired acceleration on the nominal model.

    Subclasses set ``self.params`` through ``__init__`` here and implement ``step``; they
    call :meth:`command` with their desired world acceleration. Laws without internal
    state inherit the (empty) :meth:`get_state` / :meth:`set_state`.
    """

    INPUTS = POSITION_INPUTS
    OUTPUTS = POSITION_OUTPUTS

    def __init__(self, params):
        self.params = params
        self.m_nom = float(params.m_nom)
        self.g = float(params.g)
        self.tilt_max = float(params.tilt_max)
        self.t_min = 0.1 * self.m_nom * self.g

    def initial_outputs(self, t0):
        """Hover thrust, level attitude (SPEC §7): (m_nom·g, 0, 0)."""
        return (self.m_nom * self.g, 0.0, 0.0)

    def command(self, ax, ay, az, psid):
        """(T, φd, θd) for the desired world acceleration (ax, ay, az)."""
        return accel_to_command(ax, ay, az, psid, self.m_nom, self.g, self.t_min, self.tilt_max)

    def get_state(self):
        return {}

    def set_state(self, state):
        if state:
            raise ValueError(f"{type(self).__name__} has no internal state, got {state!r}")

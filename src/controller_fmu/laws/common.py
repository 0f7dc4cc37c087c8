"""Pieces shared by the control laws: saturation, sign, thrust/attitude extraction.

Plain floats on purpose: for 3-vectors they beat numpy by an order of
magnitude per call.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from fmu_base.params import Parameters, check_positive, invalid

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
    """Thrust and desired roll/pitch from the world-frame force u1.

    docs/controllers.md#thrust-and-angle-extraction:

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


# ---------------------------------------------------------------------------
# Shared by the position and attitude laws (baselines and proposed alike).
# ---------------------------------------------------------------------------

#: Port orders (docs/ports.md#roles-and-ports): every position controller reads these inputs ...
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


def _first_of_three(names, first, second, third):
    """Index of ``first`` in ``names``, checking ``second`` and ``third`` follow it."""
    i = names.index(first)
    if names[i : i + 3] != (first, second, third):
        raise RuntimeError(f"port table {names}: {first} {second} {third} must be consecutive")
    return i


# Where the laws find their inputs, derived once from the port tables above: ``u[REF_X + i]``
# is the reference position on axis i (x, y, z), and so on. Each group of three is
# consecutive in x, y, z (or phi, theta, psi) order; the import fails otherwise.
#: position controllers: reference position xd, yd, zd ...
REF_X = _first_of_three(POSITION_INPUTS, "xd", "yd", "zd")
#: ... reference velocity vxd, vyd, vzd ...
REF_V = _first_of_three(POSITION_INPUTS, "vxd", "vyd", "vzd")
#: ... reference acceleration axd, ayd, azd ...
REF_A = _first_of_three(POSITION_INPUTS, "axd", "ayd", "azd")
#: ... desired yaw psid ...
REF_PSI = POSITION_INPUTS.index("psid")
#: ... vehicle position x, y, z ...
POS_X = _first_of_three(POSITION_INPUTS, "x", "y", "z")
#: ... and vehicle velocity vx, vy, vz.
POS_V = _first_of_three(POSITION_INPUTS, "vx", "vy", "vz")
#: attitude controllers: set-points phid, thetad, psid ...
ATT_REF = _first_of_three(ATTITUDE_INPUTS, "phid", "thetad", "psid")
#: ... yaw rate and acceleration set-points dpsid, ddpsid ...
ATT_DPSI = ATTITUDE_INPUTS.index("dpsid")
ATT_DDPSI = ATTITUDE_INPUTS.index("ddpsid")
#: ... measured attitude phi, theta, psi and body rates p, q, r (x_l = u[ATT_XL])
ATT_X = _first_of_three(ATTITUDE_INPUTS, "phi", "theta", "psi")
ATT_W = _first_of_three(ATTITUDE_INPUTS, "p", "q", "r")
if ATT_W != ATT_X + 3:
    raise RuntimeError(f"port table {ATTITUDE_INPUTS}: the rates must follow the angles")
ATT_XL = slice(ATT_X, ATT_X + 6)

#: Unit and description of every controller port (docs/ports.md), for the FMU declarations.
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
    """FMU declarations (:class:`fmu_base.ports.Var`) of controller ports, in ``names`` order.

    Parameters
    ----------
    names : sequence of str
        Port names, keys of :data:`PORT_DOC`.
    interval : bool
        True for commands held over [t_k, t_{k+1})
        (docs/timing.md#interval-and-instant-outputs).
    """
    from fmu_base.ports import real_var

    return tuple(real_var(n, *PORT_DOC[n], interval=interval) for n in names)


def axis_param_vars(cls, prefix, unit, description, axes=AXES_XYZ):
    """Declare the per-axis fields ``prefix_<axis>`` of ``cls`` as FMU parameters.

    ``description`` may contain ``{axis}``, replaced by the axis name.
    """
    from fmu_base.ports import parameter_var

    return tuple(
        parameter_var(cls, f"{prefix}_{a}", unit, description.format(axis=a)) for a in axes
    )


def axis_triple(obj, prefix, axes=AXES_XYZ):
    """The per-axis fields ``prefix_<axis>`` of a parameter dataclass as a float tuple."""
    return tuple(float(getattr(obj, f"{prefix}_{a}")) for a in axes)


def axis_names(prefix, axes=AXES_XYZ):
    """Field names ``prefix_<axis>``, for validation calls."""
    return tuple(f"{prefix}_{a}" for a in axes)


#: The one file of the position baselines' default gains (written by
#: ``quadfmu tune-baselines --update-defaults``, bundled into every FMU).
BASELINE_GAINS_PATH = Path(__file__).resolve().parent.parent / "data" / "baseline_gains.json"


def load_baseline_gains(law: str, names, path=None) -> dict:
    """Default gains of one position baseline from :data:`BASELINE_GAINS_PATH`.

    Parameters
    ----------
    law : {"pid", "bs", "smc"}
        Key of the baseline in the file.
    names : sequence of str
        The gain fields the law expects; the file must give exactly these.
    path : str or pathlib.Path, optional
        Another file of the same layout (default :data:`BASELINE_GAINS_PATH`).

    Returns
    -------
    dict
        ``{name: float}`` in ``names`` order.

    Raises
    ------
    ValueError
        When the law is missing, a gain is missing or unknown, or a value is not a
        finite number.
    """
    path = BASELINE_GAINS_PATH if path is None else Path(path)
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    gains = data.get("gains", {}).get(law)
    if not isinstance(gains, dict):
        raise ValueError(f"{path}: no gains for the position baseline {law!r}")
    missing = [n for n in names if n not in gains]
    extra = sorted(set(gains) - set(names))
    if missing or extra:
        raise ValueError(
            f"{path}: gains of {law!r} must be exactly {', '.join(names)}"
            f" (missing: {', '.join(missing) or '-'}; unknown: {', '.join(extra) or '-'})"
        )
    out = {}
    for n in names:
        v = gains[n]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{path}: gain {law}.{n}={v!r} is not a finite number")
        out[n] = float(v)
    return out


@dataclass(frozen=True)
class NominalModel(Parameters):
    """The vehicle model every position controller knows; base of their parameter classes.

    Parameters
    ----------
    m_nom : float
        Vehicle mass known to the controller, kg (> 0); the paper's 1.5 kg.
    g : float
        Gravitational acceleration fed forward, m/s^2 (> 0).
    tilt_max : float
        Limit of the desired roll and pitch angles, rad, in (0, pi/2).
    """

    m_nom: float = 1.5
    g: float = G_DEFAULT
    tilt_max: float = 0.5

    def validate(self):
        """``m_nom``, ``g`` > 0 and 0 < ``tilt_max`` < pi/2; subclasses extend it."""
        check_positive(self, "m_nom", "g", "tilt_max")
        if not self.tilt_max < 0.5 * math.pi:
            raise invalid("tilt_max", self.tilt_max, "it must be < pi/2 rad")


def accel_to_command(ax, ay, az, psid, m_nom, g, t_min, tilt_max):
    """(T, φd, θd) for a desired world acceleration ``a``, gravity fed forward.

    docs/controllers.md#thrust-and-angle-extraction:

    u1 = m_nom·(a + [0, 0, g]), then :func:`thrust_and_angles`.
    """
    return thrust_and_angles(m_nom * ax, m_nom * ay, m_nom * (az + g), psid, t_min, tilt_max)


class NominalPositionLaw:
    """Base of the position baselines: a desired acceleration on the nominal model.

    Subclasses set ``self.params`` (a :class:`NominalModel`) through ``__init__`` here and
    implement ``step``; they call :meth:`command` with their desired world acceleration.
    Laws without internal state inherit the (empty) :meth:`get_state` / :meth:`set_state`.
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
        """Hover thrust, level attitude: (m_nom·g, 0, 0) (docs/controllers.md#commands-at-t0)."""
        return (self.m_nom * self.g, 0.0, 0.0)

    def command(self, ax, ay, az, psid):
        """(T, φd, θd) for the desired world acceleration (ax, ay, az)."""
        return accel_to_command(ax, ay, az, psid, self.m_nom, self.g, self.t_min, self.tilt_max)

    def get_state(self):
        return {}

    def set_state(self, state):
        if state:
            raise ValueError(f"{type(self).__name__} has no internal state, got {state!r}")

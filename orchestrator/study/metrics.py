"""Figures of merit computed from a record, alike for every controller
(docs/experiments.md, Metrics).

The record is the master's structured array (``time`` first, then
``component.variable`` columns). Component names are the assembly's: by
default ``trajectory``, ``position``, ``attitude`` and ``plant``; pass a
:class:`Roles` to use others.

- Position errors e = x_d − x from the trajectory's outputs and the plant's
  true states (same row, both values at t_k).
- Attitude errors against the raw set-points: φd, θd as commanded by the
  position controller (row k: the command held over [t_k, t_{k+1})), ψd from
  the trajectory; rate errors against the set-points' derivatives (ψ̇d from
  the trajectory, φ̇d and θ̇d by central differences of the record).
- Control effort ∫‖M‖dt and ∫|T − m g|dt from the applied (``*_act``)
  values, and chattering as the total variation of the commanded torques per
  second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Roles:
    """Component names of the four roles in an assembly."""

    trajectory: str = "trajectory"
    position: str = "position"
    attitude: str = "attitude"
    plant: str = "plant"


DEFAULT_ROLES = Roles()
AXES = ("x", "y", "z")
ANGLES = ("phi", "theta", "psi")
RATES = ("p", "q", "r")


def _col(rec, comp, var):
    name = f"{comp}.{var}"
    if name not in rec.dtype.names:
        raise KeyError(f"the record has no column {name!r} (needed for the metrics)")
    return np.asarray(rec[name], dtype=float)


def _rms(e):
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if e.size else float("nan")


def position_errors(rec, roles: Roles = DEFAULT_ROLES) -> dict:
    """e_x, e_y, e_z = reference − true position, per row."""
    return {
        a: _col(rec, roles.trajectory, f"{a}d") - _col(rec, roles.plant, a) for a in AXES
    }


def attitude_setpoints(rec, roles: Roles = DEFAULT_ROLES) -> dict:
    """Raw attitude set-points and their derivatives per row (see module docstring)."""
    t = np.asarray(rec["time"], dtype=float)
    phid = _col(rec, roles.position, "phid")
    thetad = _col(rec, roles.position, "thetad")
    # the last row's interval columns are NaN: hold the last command there
    for a in (phid, thetad):
        if a.size > 1 and not np.isfinite(a[-1]):
            a[-1] = a[-2]
    d = {
        "phi": phid,
        "theta": thetad,
        "psi": _col(rec, roles.trajectory, "psid"),
        "p": np.gradient(phid, t) if t.size > 1 else np.zeros_like(phid),
        "q": np.gradient(thetad, t) if t.size > 1 else np.zeros_like(thetad),
        "r": _col(rec, roles.trajectory, "dpsid"),
    }
    return d


def attitude_errors(rec, roles: Roles = DEFAULT_ROLES) -> dict:
    """Angle and rate errors (set-point − true state) per row."""
    sp = attitude_setpoints(rec, roles)
    return {k: sp[k] - _col(rec, roles.plant, k) for k in (*ANGLES, *RATES)}


def compute(rec, roles: Roles = DEFAULT_ROLES, m: float | None = None, g: float = 9.81,
            settle: float = 2.0) -> dict:
    """The standard metrics of one run, as a flat JSON-ready dict.

    Parameters
    ----------
    rec : numpy structured array
        The master's record.
    roles : Roles
        Component names.
    m : float, optional
        The plant's mass for ∫|T − m g|dt; omitted when None.
    settle : float
        Start of the "steady" window for max attitude errors, s.
    """
    t = np.asarray(rec["time"], dtype=float)
    out = {"t_end": float(t[-1]), "n_rows": int(t.size)}
    pe = position_errors(rec, roles)
    for a in AXES:
        out[f"rms_e{a}"] = _rms(pe[a])
        out[f"max_abs_e{a}"] = float(np.nanmax(np.abs(pe[a])))
    try:
        ae = attitude_errors(rec, roles)
    except KeyError:
        ae = None
    if ae is not None:
        late = t >= settle
        for k in (*ANGLES, *RATES):
            out[f"mae_e{k}"] = float(np.nanmean(np.abs(ae[k])))
        for k in ANGLES:
            out[f"max_abs_e{k}_after_{settle:g}s"] = (
                float(np.nanmax(np.abs(ae[k][late]))) if late.any() else float("nan")
            )
    names = rec.dtype.names
    p = roles.plant
    if f"{p}.Mx_act" in names:
        dt = np.diff(t)
        mk = np.sqrt(sum(_col(rec, p, f"M{a}_act")[:-1] ** 2 for a in AXES))
        out["effort_M"] = float(np.nansum(mk * dt))
        if m is not None:
            out["effort_T"] = float(np.nansum(np.abs(_col(rec, p, "T_act")[:-1] - m * g) * dt))
        sat = _col(rec, p, "saturated")[:-1]
        out["saturated_steps"] = int(np.nansum(sat > 0.5))
        out["saturated_steps_after_1s"] = int(np.nansum(sat[t[:-1] >= 1.0] > 0.5))
    att = roles.attitude
    if f"{att}.Mx" in names and t.size > 2:
        dur = t[-2] - t[0]
        tv = 0.0
        for a in AXES:
            mcol = _col(rec, att, f"M{a}")[:-1]
            tv += float(np.nansum(np.abs(np.diff(mcol))))
        out["chattering_M"] = tv / dur if dur > 0 else float("nan")
    return out

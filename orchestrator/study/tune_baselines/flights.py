"""Scoring one gain set of ``quadfmu tune-baselines`` (worker side), and Nelder–Mead.

:func:`evaluate` flies the stability check and then the tuning flight
(:mod:`orchestrator.study.tune_baselines` gives the procedure and the penalties);
:func:`scaled`, :func:`knobs_of` and :func:`gains_from_knobs` move between gain sets and
the searched knobs; :func:`nelder_mead` is stage 2 for one baseline.
"""

from __future__ import annotations

import math

import numpy as np

from orchestrator.study.common import Flight, fly, log
from orchestrator.study.tune_baselines.options import (
    CHECK_FLIGHT,
    CHECK_T_END,
    CHECK_TOL,
    KNOBS,
    PENALTY,
    RECORD,
    TUNING_FLIGHT,
    placeholders,
)


def score(rec) -> dict:
    """RMS position errors of a record and J = sqrt(Σ rms²)."""
    rms = {}
    for a in "xyz":
        e = np.asarray(rec[f"trajectory.{a}d"], float) - np.asarray(rec[f"plant.{a}"], float)
        e = e[np.isfinite(e)]
        rms[f"rms_e{a}"] = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
    j = math.sqrt(sum(v * v for v in rms.values()))
    return {"J": j, **rms}


def _fly_tuning(law, gains, params, t_end, fmu_dir, record=RECORD, stop=None):
    """(record, failure reason or None, time reached) of one tuning-procedure flight."""
    from orchestrator.cosim.master import SimulationError

    p = dict(params)
    p.update({f"position.{k}": float(v) for k, v in gains.items()})
    f = Flight(position=law, attitude="mfismc", params=p, t_end=t_end, fmu_dir=fmu_dir,
               record=tuple(record))
    try:
        return fly(f, stop=stop), None, t_end
    except SimulationError as e:
        rec = e.result
        return rec, str(e).splitlines()[0][:300], float(rec["time"][-1]) if len(rec) else 0.0


def check_step(law, gains, fmu_dir, stop=None) -> dict:
    """The stability check: the 1 m hover step of :data:`CHECK_FLIGHT`.

    Passed when the flight completes, is within :data:`CHECK_TOL` of the target over its
    last second and no rotor saturates at any step.

    Returns
    -------
    dict
        ``ok``, ``dist`` (max distance to the target over the last second, m),
        ``saturated`` (rotor-saturated steps), ``penalty`` (0 when ok) and ``failed``
        (reason or None).
    """
    rec, failed, t_reached = _fly_tuning(law, gains, CHECK_FLIGHT, CHECK_T_END, fmu_dir,
                                         (*RECORD, "plant.saturated"), stop)
    if failed:
        return {"ok": False, "dist": math.nan, "saturated": -1,
                "failed": f"check step: {failed}",
                "penalty": PENALTY * (3.0 - t_reached / CHECK_T_END)}
    t = np.asarray(rec["time"], float)
    d = np.sqrt(sum((np.asarray(rec[f"trajectory.{a}d"], float)
                     - np.asarray(rec[f"plant.{a}"], float)) ** 2 for a in "xyz"))
    late = d[t >= CHECK_T_END - 1.0]
    dist = float(np.max(late)) if late.size and np.all(np.isfinite(late)) else math.inf
    sat = int(np.nansum(np.asarray(rec["plant.saturated"], float) > 0.5))
    res = {"dist": dist, "saturated": sat}
    if dist >= CHECK_TOL:
        return {**res, "ok": False, "penalty": PENALTY * (2.0 + min(dist, 1.0)),
                "failed": f"check step: {dist:.3g} m from the target after "
                          f"{CHECK_T_END - 1:g} s (>= {CHECK_TOL:g} m)"}
    if sat:
        return {**res, "ok": False, "penalty": PENALTY * (1.0 + min(sat / 1000.0, 1.0)),
                "failed": f"check step: a rotor saturated in {sat} steps"}
    return {**res, "ok": True, "failed": None, "penalty": 0.0}


def evaluate(job, stop=None) -> dict:
    """Score one gain set: the stability check, then the tuning flight (module docstring).

    Parameters
    ----------
    job : tuple
        ``(law, gains, t_end, fmu_dir[, with_check])``; ``gains`` maps gain fields to
        values; ``with_check`` (default True) False skips the stability check (the raw
        score of the tuning flight, used for the placeholders' reference score).

    Returns
    -------
    dict
        ``J`` (m, or the penalty), ``rms_e*``, ``failed`` (reason or None), ``t_reached``
        (on the tuning flight), ``check`` (the check's result, or None).

    ``stop`` is the caller's stop object (in-process).
    """
    law, gains, t_end, fmu_dir, *rest = job
    with_check = rest[0] if rest else True
    nan = {"rms_ex": math.nan, "rms_ey": math.nan, "rms_ez": math.nan}
    ck = None
    if with_check:
        ck = check_step(law, gains, fmu_dir, stop)
        if not ck["ok"]:
            return {"J": ck["penalty"], **nan, "failed": ck["failed"], "t_reached": 0.0,
                    "check": ck}
    rec, failed, t_reached = _fly_tuning(law, gains, TUNING_FLIGHT, t_end, fmu_dir, stop=stop)
    if failed:
        return {"J": PENALTY * (2.0 - t_reached / t_end), **nan, "failed": failed,
                "t_reached": t_reached, "check": ck}
    s = score(rec)
    if not math.isfinite(s["J"]):
        return {**s, "J": PENALTY * 2.0, "failed": "non-finite error", "t_reached": t_end,
                "check": ck}
    return {**s, "failed": None, "t_reached": t_end, "check": ck}


def gains_from_knobs(law: str, base: dict, values: dict) -> dict:
    """The full gain dict: ``base`` with every knob's fields set to its value."""
    g = dict(base)
    for kn in KNOBS[law]:
        for f in kn.fields:
            g[f] = float(values[kn.name])
    return g


def knobs_of(law: str, gains: dict) -> dict:
    """Knob values of a gain dict (the first field of each knob)."""
    return {kn.name: float(gains[kn.fields[0]]) for kn in KNOBS[law]}


def scaled(law: str, s_xy: float, s_z: float) -> dict:
    """Placeholders time-scaled by s_xy (x, y gains) and s_z (z gains)."""
    p = placeholders(law)
    v = knobs_of(law, p)
    for kn in KNOBS[law]:
        v[kn.name] *= (s_xy if kn.group == "xy" else s_z) ** kn.power
    return gains_from_knobs(law, p, v)


def nelder_mead(job, stop=None) -> dict:
    """Stage 2 for one baseline (runs in its own process); returns the evaluation history
    (``stop``: the caller's stop object, in-process)."""
    from scipy.optimize import minimize

    law, start, t_end, fmu_dir, maxfev = job
    knobs = KNOBS[law]
    base = placeholders(law)
    p0 = knobs_of(law, base)
    x0 = np.log([start[k.name] for k in knobs])
    lo = np.log([p0[k.name] * 1e-2 for k in knobs])
    hi = np.log([p0[k.name] * 1e3 for k in knobs])
    simplex = np.vstack([x0] + [x0 + math.log(2.0) * np.eye(len(knobs))[i]
                                for i in range(len(knobs))])
    simplex = np.clip(simplex, lo, hi)
    cache: dict = {}
    history: list = []

    def fun(x):
        key = tuple(np.round(x, 12))
        if key not in cache:
            vals = {k.name: float(math.exp(xi)) for k, xi in zip(knobs, x, strict=True)}
            res = evaluate((law, gains_from_knobs(law, base, vals), t_end, fmu_dir), stop)
            cache[key] = res["J"]
            history.append({"knobs": vals, **res})
            if len(history) % 10 == 0:
                best = min(h["J"] for h in history)
                log(f"tune {law}: Nelder-Mead {len(history)}/{maxfev}, best J {best:.6f} m")
        return cache[key]

    minimize(fun, x0, method="Nelder-Mead", bounds=list(zip(lo, hi, strict=True)),
             options={"maxfev": maxfev, "initial_simplex": simplex, "xatol": 1e-3,
                      "fatol": 1e-8})
    return {"law": law, "history": history}


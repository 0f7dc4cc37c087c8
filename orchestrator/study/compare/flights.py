"""The flights of ``quadfmu compare`` and what each one measures (worker side).

:func:`jobs_for` lists every flight of a comparison; :func:`run_job` flies one and returns
its metrics at full rate with decimated signals for the figures; the attitude figures of
merit (settling time, overshoot, steady-state error) are :func:`attitude_summary`'s.
Errors are against the raw set-points (docs/experiments.md, Attitude errors).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import numpy as np

from orchestrator.fmubuild.catalogue import BASELINES, PROPOSED
from orchestrator.study.common import Flight, fly
from orchestrator.study.compare.options import (
    ANGLES,
    AXES,
    CONTROLLERS,
    PLANT_MASS,
    RECORD,
    RECORD_ASMC,
    SETTLE_FLOOR,
    STEADY_AFTER,
    CompareOptions,
    Job,
)

# -- attitude figures of merit ----------------------------------------------------------


def settling_time(t, e, frac: float = 0.02, floor: float = 0.0) -> float:
    """Time after which |e| stays within the band ``max(frac·|e(t0)|, floor)``.

    Parameters
    ----------
    t, e : array_like
        Time and error samples (NaNs are ignored).
    frac : float
        Band as a fraction of the initial error.
    floor : float
        Smallest band (same unit as ``e``).

    Returns
    -------
    float
        Seconds from ``t[0]`` to the first sample after the last one outside the band;
        0 if no sample is outside; NaN if the last sample is outside (never settles).
    """
    t, e = np.asarray(t, float), np.asarray(e, float)
    ok = np.isfinite(e)
    t, e = t[ok], e[ok]
    if e.size == 0:
        return math.nan
    band = max(frac * abs(e[0]), floor)
    out = np.flatnonzero(np.abs(e) > band)
    if out.size == 0:
        return 0.0
    if out[-1] == e.size - 1:
        return math.nan
    return float(t[out[-1] + 1] - t[0])


def overshoot(e) -> tuple[float, float]:
    """Largest excursion of the error past zero, to the side opposite its initial value.

    Parameters
    ----------
    e : array_like
        Error samples (NaNs are ignored), ``e[0]`` the initial error.

    Returns
    -------
    (overshoot, percent) : tuple of float
        The excursion (unit of ``e``, ≥ 0) and as a percentage of |e(0)| (NaN when
        e(0) = 0, in which case the excursion is max |e|).
    """
    e = np.asarray(e, float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return math.nan, math.nan
    e0 = e[0]
    if e0 == 0.0:
        return float(np.max(np.abs(e))), math.nan
    ov = max(0.0, float(np.max(-math.copysign(1.0, e0) * e)))
    return ov, 100.0 * ov / abs(e0)


def steady_state_error(t, e, window: float) -> float:
    """Mean |e| over the last ``window`` seconds."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    sel = (t >= t[-1] - window) & np.isfinite(e)
    return float(np.mean(np.abs(e[sel]))) if sel.any() else math.nan


def _max_abs_last(t, e, window: float) -> float:
    """Largest |e| over the last ``window`` seconds."""
    sel = (t >= t[-1] - window) & np.isfinite(e)
    return float(np.max(np.abs(e[sel]))) if sel.any() else math.nan


def attitude_summary(t, errors: Mapping, frac=0.02, floor=SETTLE_FLOOR, window=20.0,
                     late=2.0) -> dict:
    """Per angle: settling time, steady-state error, overshoot, max |e| (after ``late`` s).

    ``errors`` maps ``phi theta psi`` to error arrays in rad; results are in s, deg and %.
    ``steady_state_deg`` is the mean |e| and ``max_abs_last_deg`` the largest |e| over the
    last ``window`` s (the amplitude of an error that never settles).
    """
    t = np.asarray(t, float)
    out = {}
    for a in ANGLES:
        e = np.asarray(errors[a], float)
        ov, ovp = overshoot(e)
        sel = (t >= late) & np.isfinite(e)
        out[a] = {
            "e0_deg": math.degrees(float(e[0])),
            "settling_s": settling_time(t, e, frac, floor),
            "band_deg": math.degrees(max(frac * abs(float(e[0])), floor)),
            "steady_state_deg": math.degrees(steady_state_error(t, e, window)),
            "max_abs_last_deg": math.degrees(_max_abs_last(t, e, window)),
            "overshoot_deg": math.degrees(ov),
            "overshoot_pct": ovp,
            "max_abs_deg": math.degrees(float(np.nanmax(np.abs(e)))),
            f"max_abs_after_{late:g}s_deg": (math.degrees(float(np.max(np.abs(e[sel]))))
                                             if sel.any() else math.nan),
        }
    return out


def run_job(job: Job, stop=None) -> dict:
    """Fly one comparison run; metrics at full rate, signals decimated (worker side;
    ``stop``: the caller's stop object, in-process)."""
    from orchestrator.cosim.master import SimulationError
    from orchestrator.study import metrics

    t0 = time.perf_counter()
    failed = None
    try:
        rec = fly(job.flight, stop=stop)
    except SimulationError as e:
        rec, failed = e.result, str(e).splitlines()[0][:300]
    wall = time.perf_counter() - t0
    res = {"key": job.key, "group": job.group, "attitude": job.attitude, "seed": job.seed,
           "failed": failed, "wall_s": wall, **dict(job.extra)}
    if len(rec) < 3:
        return res
    t = np.asarray(rec["time"], float)
    res["metrics"] = metrics.compute(rec, m=PLANT_MASS)
    ae = metrics.attitude_errors(rec)
    res["att_metrics"] = attitude_summary(t, ae, job.settle_frac, job.settle_floor,
                                          job.ss_window)
    if "position.Fhat_z" in rec.dtype.names:
        res.update(_fhat_summary(rec, t, job.ss_window))
    pe = metrics.position_errors(rec)
    res["metrics"].update(_steady_rms(t, pe))
    res["series"] = _series(rec, t, pe, ae, metrics.attitude_setpoints(rec), job.plot_every)
    return res


def _fhat_summary(rec, t, window: float) -> dict:
    """The ASMC network's estimate: max |F̂| after 1 s, mean F̂_z over the last ``window`` s."""
    late, tail = t >= 1.0, t >= t[-1] - window
    fh = np.vstack([np.asarray(rec[f"position.Fhat_{a}"], float) for a in AXES])
    return {"fhat_max_abs": float(np.nanmax(np.abs(fh[:, late]))) if late.any() else 0.0,
            "fhat_z_tail_mean": float(np.nanmean(fh[2, tail]))}


def _steady_rms(t, pe: Mapping) -> dict:
    """RMS position errors after :data:`STEADY_AFTER` (``rms_e{x,y,z}_steady``)."""
    steady = t >= STEADY_AFTER
    out = {}
    for a in AXES:
        e = pe[a][steady]
        e = e[np.isfinite(e)]
        out[f"rms_e{a}_steady"] = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
    return out


def _series(rec, t, pe: Mapping, ae: Mapping, sp: Mapping, k: int) -> dict:
    """The signals of the figures, every ``k``-th row."""
    return {
        "t": t[::k],
        **{f"e_{a}": pe[a][::k] for a in AXES},
        **{f"{a}": np.asarray(rec[f"plant.{a}"], float)[::k] for a in ANGLES},
        **{f"{a}_sp": sp[a][::k] for a in ANGLES},
        **{f"e_{a}": ae[a][::k] for a in ANGLES},
    }


# -- the flights of a comparison --------------------------------------------------------


def jobs_for(options: CompareOptions) -> list[Job]:
    """Every flight of a comparison, in a fixed order (ASMC first: the slowest)."""
    base = {}
    if options.scenario == "mass-20":
        base["position.m_nom"] = options.m_nom_believed
    common = dict(settle_frac=options.settle_frac, settle_floor=options.settle_floor,
                  ss_window=options.ss_window, plot_every=options.plot_every)

    def mk(key, group, att, seed=0, plant=None):
        _, pos, pp = CONTROLLERS[key]
        params = dict(base)
        params.update({f"position.{k}": v for k, v in pp.items()})
        if pos == "asmc":
            params["position.seed"] = seed
        params.update(plant or {})
        f = Flight(assembly=options.assembly, position=pos, attitude=att, params=params,
                   t_end=options.t_end, fmu_dir=options.fmu_dir,
                   record=RECORD_ASMC if pos == "asmc" else RECORD,
                   label=f"{key}/{att}/seed {seed}")
        return Job(key, group, att, seed, f, **common)

    jobs = []
    for key in ("asmc-paper", "asmc-active"):
        jobs += [mk(key, "table", "mfismc", s) for s in range(options.seeds)]
    if options.scenario == "mass-20":
        jobs.append(mk("asmc-active-noadapt", "table", "mfismc", 0))
    jobs.append(mk("asmc-paper", "attitude", "pid", 0))
    if options.noise:
        noise = {"plant.noise_std": options.noise_std}
        jobs += [mk("asmc-paper", "noise", a, 0, noise) for a in ("mfismc", "pid")]
    jobs += [mk(k, "table", PROPOSED[1]) for k in BASELINES]
    return jobs

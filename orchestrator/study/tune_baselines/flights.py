"""``quadfmu tune-baselines``: one documented tuning procedure for every position baseline.

The paper gives no gains for its position baselines (PID, backstepping, SMC), so every
baseline is tuned here by the same procedure, on a flight that is **not** the scored one
(SPEC §6), to the same metric as the comparison:

Tuning flight (:data:`TUNING_FLIGHT`)
    The upward spiral (trajectory ``shape = 2``: radius 0.5 m, period 30 s, climbing at
    0.15 m/s from z = 1 m, ψd = 0.5·sin(ωt)), which excites z too; the plant starts at
    (0.35, 0.15, 0.7) m, (φ, θ, ψ) = (−0.05, 0.08, −0.1) rad, an error of
    (0.15, −0.15, 0.3) m from the spiral's start, and d1 has phase 0 rad (the paper's
    circle: 0.55 m below its start, phase 50 rad). Attitude loop: the MFISMC, as in the
    comparison. Horizon :attr:`TuneOptions.t_end` (default 15 s), step 1 ms.
Stability check (:data:`CHECK_FLIGHT`)
    Before the tuning flight, every gain set must close the loop on a 1 m hover step
    (trajectory ``shape = 3``) from the tuning flight's initial state to
    (0.95, −0.33, 1.34) m: it must be within :data:`CHECK_TOL` = 5 cm of the point over
    the last second of :data:`CHECK_T_END` = 5 s, **without saturating a rotor**. Without
    it, the short spiral (initial error 0.36 m) rewards gains so high that a 1 m error
    demands more thrust than the rotors give (4·b·w_max² = 44 N): a saturated rotor set
    leaves the attitude loop without torque and, depending on the initial attitude, the
    vehicle is lost (prototype: tuned gains that passed the step from one initial
    attitude lost the vehicle from (±0.1, ±0.1, ±0.1) rad). Commanded vertical
    accelerations below −g are as dangerous: the thrust/attitude extraction of SPEC §4
    (T = ‖u1‖, the tilt clipped) then commands a large thrust with the vehicle upright.
    No saturation on the step keeps a baseline in the regime its design assumes, and
    was robust to the initial attitude in every case tried.
Metric
    J = sqrt(rms_ex² + rms_ey² + rms_ez²) over the whole tuning flight (m). Penalties,
    far above any flown score and graded, so the search is pushed away from instability:
    a check step that fails at t scores ``PENALTY·(3 − t/CHECK_T_END)``, one that does
    not arrive ``PENALTY·(2 + min(d, 1 m))``, one that saturates a rotor in n steps
    ``PENALTY·(1 + min(n/1000, 1))``, a tuning flight that fails at t
    ``PENALTY·(2 − t/t_end)``.
Knobs
    x and y share their gains (the vehicle and both flights are symmetric in x, y); z
    has its own. PID: kp, kd, ki and the integrator clamp ``i_max``; BS: c1, c2; SMC:
    λ, k, φ_b. Every knob is searched in log space.
Stage 1: bandwidth grid
    Starting from the law's hand-picked placeholders, the x–y and the z gains are
    time-scaled by s_xy and s_z (a gain of unit s⁻ⁿ, or m·s⁻ⁿ, is multiplied by sⁿ:
    every closed-loop pole of the nominal model moves by the factor s; the PID's clamp
    ``i_max``, an authority, is not scaled) over the grid
    :attr:`TuneOptions.grid`² (default 0.5 … 4, i.e. up to 4× the placeholders'
    bandwidth: strong enough gains are covered). The grid contains s = (1, 1), the
    placeholders.
Stage 2: Nelder–Mead
    ``scipy.optimize.minimize(method="Nelder-Mead")`` on the log-knobs from the best grid
    point, initial simplex steps ln 2 per knob, bounds of 1/100 to 1000 times the
    placeholders, a fixed budget of :attr:`TuneOptions.fev_per_knob` evaluations per knob.
Stage 3: selection and check
    The best evaluated gains (which passed the check) are kept only if they beat the
    placeholders' raw score (the tuning flight alone, no check: the placeholders are
    not excused by failing the check) *and*, flown on the same flight for twice the
    horizon, still beat them (a guard against a slow divergence the short horizon
    hides). Otherwise the placeholders are kept: a baseline is never detuned.

Everything is deterministic (deterministic flights, deterministic optimiser, results in
job order), so a rerun reproduces the gains. Grid flights run in parallel processes
(:func:`~orchestrator.study.common.parallel_map`); the baselines' Nelder–Mead
searches run side by side, one process each.

Only ``--update-defaults`` rewrites the committed ``src/controller_fmu/data/
baseline_gains.json`` (which the baseline laws read for their defaults, so the FMUs'
default parameters are the tuned gains once the FMUs are rebuilt); every run writes its
result under ``--out`` and reports how it differs from the committed gains.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from orchestrator.study.common import REPO, Flight, fly, log, parallel_map

#: the committed gains file (read by the baseline laws)
GAINS_FILE = REPO / "src" / "controller_fmu" / "data" / "baseline_gains.json"
LAWS = ("pid", "bs", "smc")
#: unit of the penalties (module docstring), far above any flown J
PENALTY = 10.0

#: the tuning flight's overrides of the paper assembly (module docstring)
TUNING_FLIGHT = {
    "trajectory.shape": 2,
    "trajectory.radius": 0.5,
    "trajectory.period": 30.0,
    "trajectory.cz": 1.0,
    "trajectory.vz": 0.15,
    "trajectory.psi_amp": 0.5,
    "plant.x0": 0.35,
    "plant.y0": 0.15,
    "plant.z0": 0.7,
    "plant.phi0": -0.05,
    "plant.theta0": 0.08,
    "plant.psi0": -0.1,
    "plant.d1_phase": 0.0,
}
RECORD = ("trajectory.xd", "trajectory.yd", "trajectory.zd", "plant.x", "plant.y", "plant.z")

#: the stability check: from the tuning flight's initial state, hover at a point 1 m
#: away (0.6, -0.48, 0.64) m, psi_c = 0.2 rad; it must be within CHECK_TOL of it over the
#: last second of CHECK_T_END
CHECK_FLIGHT = {
    **{k: v for k, v in TUNING_FLIGHT.items() if k.startswith("plant.")},
    "trajectory.shape": 3,
    "trajectory.cx": 0.95,
    "trajectory.cy": -0.33,
    "trajectory.cz": 1.34,
    "trajectory.psi_c": 0.2,
}
CHECK_T_END = 5.0
CHECK_TOL = 0.05


@dataclass(frozen=True)
class Knob:
    """One searched quantity: the gain fields it sets, its time exponent and axis group.

    Attributes
    ----------
    name : str
    fields : tuple of str
        Gain fields set to the knob's value (x and y share one knob).
    power : int
        n of the unit s⁻ⁿ (or m·s⁻ⁿ): time-scaling by s multiplies the gain by sⁿ
        (0: not scaled by the grid).
    group : {"xy", "z"}
        Which grid factor scales it.
    """

    name: str
    fields: tuple
    power: int
    group: str


def _k(name, power):
    stem, grp = name.rsplit("_", 1)
    fields = (f"{stem}_x", f"{stem}_y") if grp == "xy" else (f"{stem}_z",)
    return Knob(name, fields, power, grp)


KNOBS = {
    "pid": tuple(_k(n, p) for n, p in (("kp_xy", 2), ("kd_xy", 1), ("ki_xy", 3),
                                       ("i_max_xy", 0), ("kp_z", 2), ("kd_z", 1),
                                       ("ki_z", 3), ("i_max_z", 0))),
    "bs": tuple(_k(n, p) for n, p in (("c1_xy", 1), ("c2_xy", 1), ("c1_z", 1), ("c2_z", 1))),
    "smc": tuple(_k(n, p) for n, p in (("lam_xy", 1), ("k_xy", 2), ("phi_xy", 1),
                                       ("lam_z", 1), ("k_z", 2), ("phi_z", 1))),
}  # fmt: skip


#: Hand-picked starting gains of every baseline (documented in the laws' docstrings):
#: triple poles at −ω for the PID (kd = 3ω, kp = 3ω², ki = ω³), ω = 2 rad/s in x, y and
#: 3 rad/s in z; the same bandwidths for BS (c1 = c2 = ω) and SMC (λ = ω, k/φ_b = 1.5ω
#: in x, y; 3.3ω in z). They live here, not in the laws, so that no process that flies
#: FMUs imports the FMUs' bundled package (SPEC §10).
PLACEHOLDERS = {
    "pid": {"kp_x": 12.0, "kp_y": 12.0, "kp_z": 27.0, "kd_x": 6.0, "kd_y": 6.0, "kd_z": 9.0,
            "ki_x": 8.0, "ki_y": 8.0, "ki_z": 27.0,
            "i_max_x": 2.0, "i_max_y": 2.0, "i_max_z": 4.0},
    "bs": {"c1_x": 2.0, "c1_y": 2.0, "c1_z": 3.0, "c2_x": 2.0, "c2_y": 2.0, "c2_z": 3.0},
    "smc": {"lam_x": 2.0, "lam_y": 2.0, "lam_z": 3.0, "k_x": 1.5, "k_y": 1.5, "k_z": 3.0,
            "phi_x": 0.5, "phi_y": 0.5, "phi_z": 0.3},
}


def placeholders(law: str) -> dict:
    """The hand-picked starting gains of a baseline (every gain field of its file entry)."""
    if law not in PLACEHOLDERS:
        raise ValueError(f"unknown baseline {law!r}: choose one of {', '.join(LAWS)}")
    return dict(PLACEHOLDERS[law])


@dataclass(frozen=True)
class TuneOptions:
    """Settings of one tuning run (see the module docstring).

    Attributes
    ----------
    out : str
        Output folder.
    laws : tuple of str
        Baselines to tune (keys of :data:`KNOBS`).
    t_end : float
        Tuning-flight horizon, s.
    grid : tuple of float
        Bandwidth factors of stage 1 (each of s_xy, s_z); must contain 1.
    fev_per_knob : int
        Nelder–Mead budget per knob (stage 2).
    update_defaults : bool
        Rewrite :data:`GAINS_FILE` with the result.
    fmu_dir : str or None
    workers : int or None
    gains_file : str
        The committed gains file (compared against; rewritten by ``update_defaults``).
    """

    out: str
    laws: tuple = LAWS
    t_end: float = 15.0
    grid: tuple = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
    fev_per_knob: int = 12
    update_defaults: bool = False
    fmu_dir: str | None = None
    workers: int | None = None
    gains_file: str = str(GAINS_FILE)

    def __post_init__(self):
        for law in self.laws:
            if law not in KNOBS:
                raise ValueError(f"unknown baseline {law!r}: choose from {', '.join(LAWS)}")
        if 1.0 not in self.grid or any(not (s > 0) for s in self.grid):
            raise ValueError(f"grid={self.grid!r}: factors must be > 0 and include 1.0")
        if not (self.t_end > 0) or self.fev_per_knob < 1:
            raise ValueError("t_end must be > 0 and fev_per_knob >= 1")


# --------------------------------------------------------------------------- evaluation


def score(rec) -> dict:
    """RMS position errors of a record and J = sqrt(Σ rms²)."""
    rms = {}
    for a in "xyz":
        e = np.asarray(rec[f"trajectory.{a}d"], float) - np.asarray(rec[f"plant.{a}"], float)
        e = e[np.isfinite(e)]
        rms[f"rms_e{a}"] = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
    j = math.sqrt(sum(v * v for v in rms.values()))
    return {"J": j, **rms}


def _fly_tuning(law, gains, params, t_end, fmu_dir, record=RECORD):
    """(record, failure reason or None, time reached) of one tuning-procedure flight."""
    from orchestrator.cosim.master import SimulationError

    p = dict(params)
    p.update({f"position.{k}": float(v) for k, v in gains.items()})
    f = Flight(position=law, attitude="mfismc", params=p, t_end=t_end, fmu_dir=fmu_dir,
               record=tuple(record))
    try:
        return fly(f), None, t_end
    except SimulationError as e:
        rec = e.result
        return rec, str(e).splitlines()[0][:300], float(rec["time"][-1]) if len(rec) else 0.0


def check_step(law, gains, fmu_dir) -> dict:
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
                                         (*RECORD, "plant.saturated"))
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


def evaluate(job) -> dict:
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
    """
    law, gains, t_end, fmu_dir, *rest = job
    with_check = rest[0] if rest else True
    nan = {"rms_ex": math.nan, "rms_ey": math.nan, "rms_ez": math.nan}
    ck = None
    if with_check:
        ck = check_step(law, gains, fmu_dir)
        if not ck["ok"]:
            return {"J": ck["penalty"], **nan, "failed": ck["failed"], "t_reached": 0.0,
                    "check": ck}
    rec, failed, t_reached = _fly_tuning(law, gains, TUNING_FLIGHT, t_end, fmu_dir)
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


def _nelder_mead(job) -> dict:
    """Stage 2 for one baseline (runs in its own process); returns the evaluation history."""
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
            res = evaluate((law, gains_from_knobs(law, base, vals), t_end, fmu_dir))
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


# --------------------------------------------------------------------------- the procedure


def _round_gains(g: dict) -> dict:
    """Gains rounded to 6 significant digits (what the file stores)."""
    return {k: float(f"{v:.6g}") for k, v in g.items()}


def _atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def gains_file_text(gains: dict, summary: dict, options: TuneOptions) -> str:
    """The JSON text of a gains file (deterministic: no dates, sorted where unordered)."""
    doc = {
        "source": (
            "quadfmu tune-baselines (orchestrator/study/tune_baselines.py): "
            f"bandwidth grid {list(options.grid)} then Nelder-Mead on log-gains, "
            f"{options.fev_per_knob} evaluations per knob, on the upward spiral of "
            f"TUNING_FLIGHT for {options.t_end:g} s with the MFISMC attitude loop; "
            "metric sqrt(rms_ex^2 + rms_ey^2 + rms_ez^2); placeholders kept unless beaten"
        ),
        "gains": {law: gains[law] for law in LAWS if law in gains},
        "tuning": {law: summary[law] for law in LAWS if law in summary},
    }
    lines = json.dumps(doc, indent=2)
    return lines + "\n"


def _diff(new: dict, old: dict) -> list[str]:
    out = []
    for law in sorted(new):
        o = old.get(law)
        if o is None:
            out.append(f"{law}: not in the committed file")
            continue
        ch = [f"{k} {o.get(k)} -> {v}" for k, v in new[law].items() if o.get(k) != v]
        out.append(f"{law}: " + ("identical to the committed gains" if not ch else
                                 "differs from the committed gains: " + ", ".join(ch)))
    return out


def tune(options: TuneOptions) -> dict:
    """Run the procedure of the module docstring; write results under ``options.out``.

    Returns
    -------
    dict
        ``gains`` (law -> gain dict chosen), ``summary`` (law -> scores before/after,
        choice), ``diff`` (lines comparing with the committed file), ``wall_time_s``.
    """
    t_start = time.perf_counter()
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    laws = tuple(options.laws)
    fd = options.fmu_dir

    # stage 1: bandwidth grid, all flights in parallel
    grid_jobs, grid_meta = [], []
    for law in laws:
        for sxy in options.grid:
            for sz in options.grid:
                grid_jobs.append((law, scaled(law, sxy, sz), options.t_end, fd))
                grid_meta.append((law, sxy, sz))
    log(f"tune-baselines: stage 1, {len(grid_jobs)} grid flights of {options.t_end:g} s")
    grid_res = parallel_map(
        evaluate, grid_jobs, workers=options.workers,
        progress=lambda d, n, _: (d % 20 == 0 or d == n) and log(f"  grid {d}/{n}"))
    grid = {law: [] for law in laws}
    for (law, sxy, sz), job, res in zip(grid_meta, grid_jobs, grid_res, strict=True):
        grid[law].append({"s_xy": sxy, "s_z": sz, "knobs": knobs_of(law, job[1]), **res})

    # stage 2: Nelder-Mead from the best grid point, one process per baseline
    nm_jobs = []
    for law in sorted(laws, key=lambda k: -len(KNOBS[k])):  # longest first
        best = min(grid[law], key=lambda r: r["J"])
        nm_jobs.append((law, best["knobs"], options.t_end, fd,
                        options.fev_per_knob * len(KNOBS[law])))
        log(f"tune {law}: best grid point s_xy={best['s_xy']:g}, s_z={best['s_z']:g}, "
            f"J {best['J']:.6f} m; Nelder-Mead, {nm_jobs[-1][-1]} flights")
    nm = {r["law"]: r["history"] for r in parallel_map(_nelder_mead, nm_jobs,
                                                      workers=options.workers)}

    # stage 3: the best admissible gains (rounded as the file stores them) against the
    # placeholders' raw score (no check), on the tuning horizon and on twice it
    cand = {}
    for law in laws:
        p = placeholders(law)
        ph = next(r for r in grid[law] if r["s_xy"] == 1.0 and r["s_z"] == 1.0)
        best = min(grid[law] + nm[law], key=lambda r: r["J"])
        g = _round_gains(gains_from_knobs(law, p, best["knobs"]))
        cand[law] = {"placeholder": p, "tuned": g, "ph": ph}
    t2 = 2.0 * options.t_end
    checks = [job for law, c in cand.items() for job in (
        (law, c["tuned"], options.t_end, fd, True), (law, c["placeholder"], options.t_end, fd,
                                                     False),
        (law, c["tuned"], t2, fd, False), (law, c["placeholder"], t2, fd, False))]
    log(f"tune-baselines: stage 3, {len(checks)} check flights")
    check_res = parallel_map(evaluate, checks, workers=options.workers)
    gains, summary = {}, {}
    for i, law in enumerate(cand):
        c = cand[law]
        after, j0, ck1, ck0 = check_res[4 * i: 4 * i + 4]
        beat = (after["failed"] is None and after["J"] < j0["J"]
                and ck1["failed"] is None and ck1["J"] <= ck0["J"])
        gains[law] = c["tuned"] if beat else _round_gains(c["placeholder"])
        phc = c["ph"]["check"]
        summary[law] = {
            "choice": "tuned" if beat else "placeholders kept (not beaten)",
            "J_placeholder": round(j0["J"], 7),
            "J_tuned": round(after["J"], 7),
            "J_placeholder_2x": round(ck0["J"], 7),
            "J_tuned_2x": round(ck1["J"], 7),
            "rms_placeholder": [round(j0[f"rms_e{a}"], 7) for a in "xyz"],
            "rms_tuned": [round(after[f"rms_e{a}"], 7) for a in "xyz"],
            "placeholder_check": "passed" if phc["ok"] else phc["failed"],
            "tuned_check": ("passed" if after["check"]["ok"] else after["check"]["failed"]),
            "evaluations": len(grid[law]) + len(nm[law]),
        }
        log(f"tune {law}: J {j0['J']:.6f} -> {after['J']:.6f} m on {options.t_end:g} s, "
            f"{ck0['J']:.6f} -> {ck1['J']:.6f} m on {t2:g} s; check step: placeholders "
            f"{summary[law]['placeholder_check']}, tuned {summary[law]['tuned_check']}: "
            f"{summary[law]['choice']}")

    committed = {}
    gf = Path(options.gains_file)
    if gf.exists():
        committed = json.loads(gf.read_text(encoding="utf-8")).get("gains", {})
    merged = {**committed, **gains}
    text = gains_file_text(merged, {**_committed_summary(gf), **summary}, options)
    _atomic_write_text(out / "baseline_gains.json", text)
    diff = _diff(gains, committed)
    if options.update_defaults:
        _atomic_write_text(gf, text)
        log(f"tune-baselines: wrote {gf} (rebuild the FMUs to fly the new defaults)")
    wall = time.perf_counter() - t_start
    result = {"options": asdict(options), "tuning_flight": TUNING_FLIGHT, "gains": gains,
              "summary": summary, "diff": diff, "wall_time_s": wall, "grid": grid,
              "nelder_mead": nm, "updated_defaults": options.update_defaults}
    _atomic_write_text(out / "tuning.json", json.dumps(result, indent=2, default=float) + "\n")
    _write_report(out, result)
    _plot_convergence(out, grid, nm)
    for line in diff:
        log(f"tune-baselines: {line}")
    log(f"tune-baselines: done in {wall:.0f} s; results in {out}")
    return result


def _committed_summary(path: Path) -> dict:
    if not path.exists():
        return {}
    return json.loads(path.read_text(encoding="utf-8")).get("tuning", {})


def _write_report(out: Path, r: dict) -> None:
    o = r["options"]
    lines = [
        "# quadfmu tune-baselines",
        "",
        f"Tuning flight: upward spiral, {o['t_end']:g} s (re-flown for {2 * o['t_end']:g} s "
        "in stage 3), "
        "MFISMC attitude loop; overrides " + ", ".join(
            f"`{k}={v}`" for k, v in r["tuning_flight"].items()) + ".",
        "",
        "Metric J = sqrt(rms_ex² + rms_ey² + rms_ez²) [m]; every candidate must first pass "
        "the stability check (1 m hover step, 5 s: within 5 cm over the last second, no "
        "rotor saturated). Procedure: bandwidth grid "
        f"{o['grid']} (x–y × z), then Nelder–Mead on log-gains, {o['fev_per_knob']} "
        "flights per knob; placeholders kept unless beaten (raw score) on both horizons.",
        "",
        "| baseline | J placeholders | J tuned | J placeholders (2×) | J tuned (2×) "
        "| check step, placeholders | check step, tuned | flights | choice |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for law, s in r["summary"].items():
        lines.append(f"| {law} | {s['J_placeholder']:.6f} | {s['J_tuned']:.6f} | "
                     f"{s['J_placeholder_2x']:.6f} | {s['J_tuned_2x']:.6f} | "
                     f"{s['placeholder_check']} | {s['tuned_check']} | "
                     f"{s['evaluations']} | {s['choice']} |")
    for law, s in r["summary"].items():
        if s["choice"] != "tuned" and s["placeholder_check"] != "passed":
            lines += ["", f"**{law}**: the placeholders, kept by the never-detune rule, do "
                      f"not pass the stability check themselves ({s['placeholder_check']}); "
                      "the rule compares them on the tuning flight alone."]
    lines += ["", "Gains chosen:", ""]
    for law, g in r["gains"].items():
        lines.append(f"- **{law}**: " + ", ".join(f"{k} = {v:g}" for k, v in g.items()))
    lines += ["", "Against the committed file:", ""] + [f"- {d}" for d in r["diff"]]
    lines += ["", f"Wall time {r['wall_time_s']:.0f} s. "
              + ("The committed file was rewritten." if r["updated_defaults"] else
                 "The committed file was not changed (use `--update-defaults`)."), "",
              "![convergence](convergence.png)", ""]
    _atomic_write_text(out / "tuning.md", "\n".join(lines))


def _plot_convergence(out: Path, grid: dict, nm: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, law in enumerate(grid):
        js = [r["J"] for r in grid[law]] + [r["J"] for r in nm.get(law, [])]
        best = np.minimum.accumulate(js)
        ax.semilogy(np.arange(1, len(js) + 1), best, f"C{i}", label=f"{law} (best so far)")
        ax.axvline(len(grid[law]) + 0.5, color=f"C{i}", ls=":", lw=0.8)
    ax.set_xlabel("flight (grid, then Nelder-Mead)")
    ax.set_ylabel("J [m]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    tmp = out / ".convergence.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out / "convergence.png")


# --------------------------------------------------------------------------- CLI


def _cmd(args) -> int:
    from orchestrator.study.verbs import new_out_dir

    out = Path(args.out) if args.out else new_out_dir(REPO / "results", "tune-baselines")
    try:
        opts = TuneOptions(
            out=str(out), laws=tuple(args.baselines), t_end=args.t_end,
            grid=tuple(float(s) for s in args.grid.split(",")),
            fev_per_knob=args.fev_per_knob, update_defaults=args.update_defaults,
            fmu_dir=args.fmu_dir, workers=args.workers)
    except ValueError as e:
        log(f"quadfmu: error: {e}")
        return 2
    r = tune(opts)
    for law, s in r["summary"].items():
        print(f"{law}: J {s['J_placeholder']:.6f} -> {s['J_tuned']:.6f} m ({s['choice']})")
    print(f"wrote {out}/tuning.md, tuning.json, baseline_gains.json ({r['wall_time_s']:.0f} s)")
    return 0


def register(subparsers) -> None:
    """Add the ``tune-baselines`` verb."""
    p = subparsers.add_parser(
        "tune-baselines",
        help="tune the position baselines (PID, BS, SMC) on the spiral tuning flight",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    p.add_argument("--baselines", nargs="+", choices=LAWS, default=list(LAWS))
    p.add_argument("--t-end", type=float, default=15.0, help="tuning-flight horizon, s")
    p.add_argument("--grid", default="0.5,0.75,1,1.5,2,3,4",
                   help="bandwidth factors of stage 1 (comma-separated, must include 1)")
    p.add_argument("--fev-per-knob", type=int, default=12,
                   help="Nelder-Mead flights per searched gain")
    p.add_argument("--workers", type=int, default=None, help="parallel processes")
    p.add_argument("--fmu-dir", default=None, help="where to find the FMUs (default: fmus/)")
    p.add_argument("--update-defaults", action="store_true",
                   help="rewrite src/controller_fmu/data/baseline_gains.json with the result")
    p.set_defaults(func=_cmd)

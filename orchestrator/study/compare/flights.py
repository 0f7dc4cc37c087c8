"""``quadfmu compare``: the paper's comparison (Table 2, Figs. 3, 5–7), flown alike for all.

Every position controller flies the paper's scenario (the assembly's 100 s circle, the
paper's initial state and d1) with the same attitude controller (MFISMC), the same step
and the same metrics (:func:`orchestrator.study.metrics.compute`):

* PositionASMC with both presets of SPEC §4, preset 0 ``paper`` and 1 ``active``, each
  over several RBF seeds (mean ± sd), and the baselines PID, BS and SMC (their default
  parameters: the tuned gains of ``baseline_gains.json``, ``quadfmu tune-baselines``);
* RMS e_x, e_y, e_z beside the paper's Table 2, control effort ∫‖M‖dt and
  ∫|T − m g|dt (applied values, true mass), chattering (total variation of the commanded
  M per second), rotor-saturated steps after 1 s and, for the ASMC, the network's
  estimate F̂ (max |F̂| after 1 s, mean F̂_z over the last 20 s);
* the attitude comparison of Figs. 5–6: MFISMC against the attitude PID, both under the
  ASMC (preset ``paper``, seed 0); per angle, on the raw set-points (SPEC §7): settling
  time (:func:`settling_time`), steady-state error (mean |e| over the last
  :attr:`CompareOptions.ss_window` s), overshoot (:func:`overshoot`);
* ``--noise``: the same two attitude controllers with measured attitude noise
  (``plant.noise_std``, default 0.005 rad, i.e. variance 2.5e-5 rad², Fig. 7): maximum
  attitude errors and overshoot;
* ``--scenario mass-20``: every position controller believes ``m_nom = 1.2`` kg while
  the plant has 1.5 kg, with an extra row, ASMC ``active`` with adaptation off
  (``position.adapt = 0``), so the network's contribution shows.

Runs are independent and run in parallel processes
(:func:`~orchestrator.study.common.parallel_map`); each worker computes the
metrics at full rate and returns them with decimated signals for the figures.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write as atomic_write_text
from orchestrator.study.common import PAPER_ASSEMBLY, REPO, Flight, fly, log, parallel_map

SCENARIOS = ("nominal", "mass-20")
#: start of the "steady" RMS columns, s (after the climb to the circle's start)
STEADY_AFTER = 5.0
#: smallest settling band, rad (0.2°; see CompareOptions)
SETTLE_FLOOR = math.radians(0.2)
PLANT_MASS = 1.5
G = 9.81
ANGLES = ("phi", "theta", "psi")
AXES = ("x", "y", "z")

#: the columns a comparison run records (every metric needs only these)
RECORD = (
    "trajectory.*",
    "plant.x", "plant.y", "plant.z", "plant.phi", "plant.theta", "plant.psi",
    "plant.p", "plant.q", "plant.r", "plant.*_act", "plant.saturated",
    "position.T", "position.phid", "position.thetad",
    "attitude.Mx", "attitude.My", "attitude.Mz",
)  # fmt: skip
RECORD_ASMC = (*RECORD, "position.Fhat_*")

#: table rows: key -> (label, position FMU key, position parameters)
CONTROLLERS = {
    "asmc-paper": ("ASMC, preset paper", "asmc", {"preset": 0}),
    "asmc-active": ("ASMC, preset active", "asmc", {"preset": 1}),
    "asmc-active-noadapt": ("ASMC, preset active, adapt = 0", "asmc",
                            {"preset": 1, "adapt": 0}),
    "pid": ("PID", "pid", {}),
    "bs": ("BS", "bs", {}),
    "smc": ("SMC", "smc", {}),
}
#: the paper's Table 2 column of each of our rows (orchestrator.study.report.PAPER_TABLE2)
PAPER_KEY = {"asmc-paper": "proposed", "asmc-active": "proposed", "pid": "pid", "bs": "bs",
             "smc": "smc"}


@dataclass(frozen=True)
class CompareOptions:
    """Settings of one comparison.

    Attributes
    ----------
    out : str
        Output folder.
    seeds : int
        RBF seeds per ASMC preset (0 … seeds−1).
    noise : bool
        Also fly the measurement-noise case (Fig. 7).
    scenario : {"nominal", "mass-20"}
    m_nom_believed : float
        Controllers' mass estimate in ``mass-20``, kg.
    noise_std : float
        Attitude measurement noise of ``--noise``, rad.
    t_end : float or None
        End time (None: the assembly's, 100 s).
    settle_frac, settle_floor : float
        Settling band: ``max(settle_frac·|e(0)|, settle_floor)`` (rad). The floor, 0.2°,
        sits above the MFISMC's residual error against the *raw* set-points (about 0.16°
        peaks along the circle: the tracking differentiator's lag behind the position
        controller's command), which 2 % of a 6° initial error (0.12°) is not.
    ss_window : float
        Steady-state window at the end of the flight, s.
    plot_every : int
        Decimation of the signals returned for the figures.
    assembly, fmu_dir : str or None
    workers : int or None
    """

    out: str
    seeds: int = 3
    noise: bool = False
    scenario: str = "nominal"
    m_nom_believed: float = 1.2
    noise_std: float = 0.005
    t_end: float | None = None
    settle_frac: float = 0.02
    settle_floor: float = SETTLE_FLOOR
    ss_window: float = 20.0
    plot_every: int = 10
    assembly: str = str(PAPER_ASSEMBLY)
    fmu_dir: str | None = None
    workers: int | None = None

    def __post_init__(self):
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario={self.scenario!r}: choose one of {', '.join(SCENARIOS)}")
        if self.seeds < 1 or self.plot_every < 1:
            raise ValueError("seeds and plot_every must be >= 1")
        if not (self.m_nom_believed > 0 and self.noise_std >= 0 and self.ss_window > 0):
            raise ValueError("m_nom_believed and ss_window must be > 0, noise_std >= 0")


@dataclass(frozen=True)
class Job:
    """One flight of the comparison (picklable)."""

    key: str
    group: str  # "table", "attitude" or "noise"
    attitude: str
    seed: int
    flight: Flight
    settle_frac: float = 0.02
    settle_floor: float = SETTLE_FLOOR
    ss_window: float = 20.0
    plot_every: int = 10
    extra: Mapping = field(default_factory=dict)


# --------------------------------------------------------------------------- metrics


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


def run_job(job: Job) -> dict:
    """Fly one comparison run; metrics at full rate, signals decimated (worker side)."""
    from orchestrator.cosim.master import SimulationError
    from orchestrator.study import metrics

    t0 = time.perf_counter()
    failed = None
    try:
        rec = fly(job.flight)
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
    names = rec.dtype.names
    if "position.Fhat_z" in names:
        late, tail = t >= 1.0, t >= t[-1] - job.ss_window
        fh = np.vstack([np.asarray(rec[f"position.Fhat_{a}"], float) for a in AXES])
        res["fhat_max_abs"] = float(np.nanmax(np.abs(fh[:, late]))) if late.any() else 0.0
        res["fhat_z_tail_mean"] = float(np.nanmean(fh[2, tail]))
    k = job.plot_every
    pe = metrics.position_errors(rec)
    steady = t >= STEADY_AFTER
    for a in AXES:
        e = pe[a][steady]
        e = e[np.isfinite(e)]
        res["metrics"][f"rms_e{a}_steady"] = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
    sp = metrics.attitude_setpoints(rec)
    res["series"] = {
        "t": t[::k],
        **{f"e_{a}": pe[a][::k] for a in AXES},
        **{f"{a}": np.asarray(rec[f"plant.{a}"], float)[::k] for a in ANGLES},
        **{f"{a}_sp": sp[a][::k] for a in ANGLES},
        **{f"e_{a}": ae[a][::k] for a in ANGLES},
    }
    return res


# --------------------------------------------------------------------------- tables


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if _is_num(v):
        return repr(float(v))
    return str(v)


def _md_cell(v, fmt: str) -> str:
    if v is None:
        return ""
    if isinstance(v, tuple):
        m, s = v
        if _is_num(m) and math.isnan(m):
            return "n/a"
        if s is None or (_is_num(s) and math.isnan(s)):
            return _md_cell(m, fmt)
        return f"{_md_cell(m, fmt)} ± {_md_cell(s, '.2g')}"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if _is_num(v):
        return "n/a" if math.isnan(v) else format(float(v), fmt)
    return str(v).replace("|", "\\|").replace("\n", " ")


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None,
                   fmt: str = ".5g", headers: Mapping | None = None) -> str:
    """A GitHub-flavoured Markdown table of ``rows`` (see :func:`write_table`)."""
    columns = list(columns) if columns is not None else _columns(rows)
    headers = headers or {}
    lines = ["| " + " | ".join(_md_cell(str(headers.get(c, c)), fmt) for c in columns) + " |",
             "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_md_cell(r.get(c), fmt) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def _columns(rows: Iterable[Mapping]) -> list[str]:
    cols: dict = {}
    for r in rows:
        for c in r:
            cols[c] = None
    return list(cols)


def write_table(rows: Sequence[Mapping], path_csv, path_md, columns: Sequence[str] | None = None,
                title: str | None = None, notes: Sequence[str] = (), fmt: str = ".5g",
                headers: Mapping | None = None) -> None:
    """Write rows as a CSV file and a Markdown file, atomically.

    Parameters
    ----------
    rows : sequence of mapping
        One mapping per row, column name to value. A value may be a number, a string,
        None (empty cell) or a ``(mean, sd)`` tuple: the CSV gets the columns ``name``
        and ``name_sd``, the Markdown one cell ``mean ± sd``.
    path_csv, path_md : str or PathLike
    columns : sequence of str, optional
        Column order (default: keys in first-seen order over the rows).
    title : str, optional
        Markdown heading (``# title``).
    notes : sequence of str
        Markdown paragraphs after the table.
    fmt : str
        Format spec of numbers in the Markdown (the CSV keeps full precision: ``repr``);
        the sd of a ``(mean, sd)`` cell is shown with two significant digits.
    headers : mapping, optional
        Markdown header text per column (default: the column name).

    Notes
    -----
    CSV cells: integers as such, floats by ``repr`` (NaN as ``nan``), None as empty,
    booleans as 0/1.
    """
    columns = list(columns) if columns is not None else _columns(rows)
    tuple_cols = {c for c in columns if any(isinstance(r.get(c), tuple) for r in rows)}
    csv_cols = []
    for c in columns:
        csv_cols.append(c)
        if c in tuple_cols:
            csv_cols.append(f"{c}_sd")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(csv_cols)
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c)
            if c in tuple_cols:
                m, s = v if isinstance(v, tuple) else (v, None)
                cells += [_csv_cell(m), _csv_cell(s)]
            else:
                cells.append(_csv_cell(v))
        w.writerow(cells)
    atomic_write_text(path_csv, buf.getvalue())
    md = []
    if title:
        md += [f"# {title}", ""]
    md.append(markdown_table(rows, columns, fmt, headers))
    for n in notes:
        md += [n, ""]
    atomic_write_text(path_md, "\n".join(md).rstrip("\n") + "\n")


def mean_sd(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (None for one value); NaNs propagate."""
    v = np.asarray(values, float)
    if v.size == 0:
        return math.nan, None
    if v.size == 1:
        return float(v[0]), None
    return float(np.mean(v)), float(np.std(v, ddof=1))


def ranking(values: Mapping[str, float]) -> list[str]:
    """Keys sorted by value, best (smallest) first; NaNs last."""
    return sorted(values, key=lambda k: (math.isnan(values[k]), values[k]))


# --------------------------------------------------------------------------- the study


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
    jobs += [mk(k, "table", "mfismc") for k in ("pid", "bs", "smc")]
    return jobs


def _table2_rows(results, options) -> list[dict]:
    from orchestrator.study.report import PAPER_TABLE2

    rows = []
    keys = [k for k in CONTROLLERS if any(r["key"] == k and r["group"] == "table"
                                          for r in results)]
    for key in keys:
        rs = [r for r in results if r["key"] == key and r["group"] == "table"]
        ok = [r for r in rs if "metrics" in r]
        row = {"controller": CONTROLLERS[key][0], "key": key, "runs": len(rs),
               "failed": sum(r["failed"] is not None for r in rs)}
        for a in AXES:
            row[f"rms_e{a}"] = mean_sd([r["metrics"][f"rms_e{a}"] for r in ok])
            pk = PAPER_KEY.get(key)
            row[f"paper_rms_e{a}"] = PAPER_TABLE2[pk][f"rms_e{a}"] if pk else None
        for a in AXES:
            row[f"rms_e{a}_steady"] = mean_sd([r["metrics"][f"rms_e{a}_steady"] for r in ok])
        for m in ("effort_M", "effort_T", "chattering_M"):
            row[m] = mean_sd([r["metrics"][m] for r in ok])
        row["sat_steps_after_1s"] = mean_sd([r["metrics"]["saturated_steps_after_1s"]
                                             for r in ok])
        if ok and "fhat_max_abs" in ok[0]:
            row["fhat_max_abs"] = mean_sd([r["fhat_max_abs"] for r in ok])
            row["fhat_z_tail_mean"] = mean_sd([r["fhat_z_tail_mean"] for r in ok])
        rows.append(row)
    return rows


TABLE2_COLUMNS = ("controller", "runs", "rms_ex", "paper_rms_ex", "rms_ey", "paper_rms_ey",
                  "rms_ez", "paper_rms_ez", "rms_ex_steady", "rms_ey_steady", "rms_ez_steady",
                  "effort_M", "effort_T", "chattering_M",
                  "sat_steps_after_1s", "fhat_max_abs", "fhat_z_tail_mean", "failed")
TABLE2_HEADERS = {
    "rms_ex": "RMS e_x [m]", "paper_rms_ex": "paper e_x", "rms_ey": "RMS e_y [m]",
    "paper_rms_ey": "paper e_y", "rms_ez": "RMS e_z [m]", "paper_rms_ez": "paper e_z",
    **{f"rms_e{a}_steady": f"e_{a}, t ≥ {STEADY_AFTER:g} s" for a in AXES},
    "effort_M": "∫‖M‖dt [N m s]", "effort_T": "∫|T−mg|dt [N s]",
    "chattering_M": "TV(M)/s [N m/s]", "sat_steps_after_1s": "saturated steps >1 s",
    "fhat_max_abs": "max |F̂| >1 s [m/s²]", "fhat_z_tail_mean": "mean F̂_z, last 20 s [m/s²]",
}


def baseline_gains_flown(options: CompareOptions) -> dict:
    """The baselines' default gains as the flown FMUs declare them, and the committed file.

    Returns
    -------
    dict
        ``flown`` (law -> {gain: start value} read from each FMU's modelDescription),
        ``committed`` (law -> gains of ``baseline_gains.json``), ``tuning`` (its summary)
        and ``stale`` (laws whose FMU defaults differ from the file: rebuild the FMUs).
    """
    from fmpy import read_model_description

    from orchestrator.cosim.assembly import load_assembly
    from orchestrator.study.common import POSITION_FMUS
    from orchestrator.study.tune_baselines import GAINS_FILE, PLACEHOLDERS

    folder = Path(load_assembly(options.assembly, fmu_dir=options.fmu_dir, check=False).fmu_dir)
    doc = json.loads(Path(GAINS_FILE).read_text(encoding="utf-8"))
    flown = {}
    for law in ("pid", "bs", "smc"):
        md = read_model_description(str(folder / POSITION_FMUS[law]), validate=False)
        starts = {v.name: float(v.start) for v in md.modelVariables
                  if v.causality == "parameter" and v.name in PLACEHOLDERS[law]}
        flown[law] = starts
    committed = doc.get("gains", {})
    stale = [law for law in flown if any(
        abs(flown[law][k] - float(committed.get(law, {}).get(k, math.nan))) > 1e-9 * max(
            1.0, abs(flown[law][k])) or math.isnan(float(committed.get(law, {}).get(k, math.nan)))
        for k in flown[law])]
    return {"flown": flown, "committed": committed, "tuning": doc.get("tuning", {}),
            "stale": stale}


def gains_note(g: Mapping) -> str:
    """A paragraph naming the baseline gains flown and how they were obtained."""
    parts = []
    for law in ("pid", "bs", "smc"):
        t = g["tuning"].get(law, {})
        how = t.get("choice", "not tuned")
        if how.startswith("placeholders kept"):
            how = "hand-picked placeholders, not beaten by the tuning"
        if "J_placeholder" in t:
            how += (f"; tuning-flight J {t['J_placeholder']:.4g} m with the placeholders, "
                    f"{t['J_tuned']:.4g} m with the best admissible gains")
        parts.append(f"{CONTROLLERS[law][0]} ({how}): "
                     + ", ".join(f"{k} = {v:.4g}" for k, v in g["flown"][law].items()))
    text = "Baseline gains flown (the FMUs' defaults): " + "; ".join(parts) + "."
    if g["stale"]:
        text += (f" **Warning:** the FMUs' defaults of {', '.join(g['stale'])} differ from "
                 "`baseline_gains.json`: rebuild the FMUs (`quadfmu build`).")
    return text


def ranking_notes(rows: Sequence[Mapping], scenario: str, gains: Mapping | None = None
                  ) -> list[str]:
    """Paragraphs comparing our ranking with the paper's, with the likely reasons."""
    from orchestrator.study.report import PAPER_TABLE2

    by = {r["key"]: r for r in rows}
    names = {"asmc-paper": "proposed", "pid": "PID", "bs": "BS", "smc": "SMC"}
    if not all(k in by for k in names):
        return []
    notes = []
    differ = []
    for a in AXES:
        ours = {names[k]: by[k][f"rms_e{a}"][0] for k in names}
        paper = {names[k]: PAPER_TABLE2[PAPER_KEY[k]][f"rms_e{a}"] for k in names}
        ro, rp = ranking(ours), ranking(paper)
        same = ro == rp
        if not same:
            differ.append(a)
        notes.append(f"- e_{a}: paper {' < '.join(rp)}; ours {' < '.join(ro)}"
                     + (" (same order)." if same else " (**differs**)."))
    head = ("**Ranking against the paper's Table 2** (the proposed controller is our ASMC "
            "with the `paper` preset, mean over seeds; smaller is better)"
            + (" — in this scenario the paper has no figures, its nominal order is shown:"
               if scenario != "nominal" else ":"))
    out = [head + "\n\n" + "\n".join(notes)]
    act = by.get("asmc-active")
    prop = by["asmc-paper"]
    if not differ:
        out.append("Our ranking agrees with the paper's on every axis.")
    else:
        reasons = []
        beaten = {a: [names[k] for k in ("pid", "bs", "smc")
                      if by[k][f"rms_e{a}"][0] < prop[f"rms_e{a}"][0]] for a in AXES}
        beaten = {a: v for a, v in beaten.items() if v}
        if beaten:
            how = ""
            if gains is not None:
                tuned = [names[k] for k in ("pid", "bs", "smc")
                         if gains["tuning"].get(k, {}).get("choice") == "tuned"]
                kept = [names[k] for k in ("pid", "bs", "smc") if names[k] not in tuned]
                how = (f" ({', '.join(tuned) or 'none'} tuned"
                       + (f"; {', '.join(kept)} kept the hand-picked placeholders, which no "
                          "admissible gain set beat" if kept else "") + ")")
            reasons.append(
                "Baselines beat the proposed controller ("
                + "; ".join(f"e_{a}: {', '.join(v)}" for a, v in beaten.items())
                + "). Our baselines went through one documented procedure "
                f"(`quadfmu tune-baselines`, on the upward spiral, not on this circle){how}; "
                "the paper's gains for them are unknown. "
                + ("A well-tuned linear law with gravity feed-forward, on a nominal model that "
                   "is exact but for drag and d1, is hard to beat on a smooth reference."
                   if scenario == "nominal" else
                   "The integral action of the PID and the high switching gain of the tuned "
                   "SMC absorb the mass error (see below), where the `paper` network learns "
                   "nothing."))
        fh = prop.get("fhat_max_abs", (math.nan, None))[0]
        reasons.append(
            "The `paper` preset's RBF network is inert (SPEC §4: ΣΦ ≈ 3e-4 along the "
            f"circle; here max |F̂| after 1 s = {fh:.2g} m/s²), so the proposed controller "
            "is the constrained SMC with the paper's gains: its x–y loop is moderate "
            "(σ = 2.8/1.8, a1·a2 = 2.5, about kp = σ·a1·a2 ≈ 7/4.5 s⁻², kd = σ + a1·a2 ≈ "
            "5.3/4.3 s⁻¹) and has no integral action; its z loop is strong (a1_z = 20.5).")
        if act is not None:
            change = ", ".join(
                f"e_{a} {100 * (act[f'rms_e{a}'][0] / prop[f'rms_e{a}'][0] - 1):+.1f} %"
                for a in AXES)
            reasons.append(f"With a working network (the `active` preset) the proposed row "
                           f"changes by {change} against `paper`.")
        if scenario == "nominal":
            ratios = [by[k][f"rms_e{a}"][0] / PAPER_TABLE2[PAPER_KEY[k]][f"rms_e{a}"]
                      for k in names for a in AXES]
            reasons.append(
                f"Our RMS errors are {min(ratios):.2g}–{max(ratios):.2g} times the paper's "
                "(the SPEC §8 prototype's were also far below them): the paper's runs differ "
                "from ours in ways it does not state (plant details, disturbance, "
                "discretisation, its baselines' gains), so its ranking is a ranking of those "
                "runs, not a property of the control laws alone.")
        out.append(f"Our ranking differs from the paper's on "
                   f"{', '.join('e_' + a for a in differ)}. Likely reasons:\n\n"
                   + "\n".join(f"{i}. {r}" for i, r in enumerate(reasons, start=1)))
    steady = []
    for a in AXES:
        vals = {names[k]: by[k][f"rms_e{a}_steady"][0] for k in names
                if f"rms_e{a}_steady" in by[k]}
        if len(vals) == len(names):
            steady.append(f"e_{a} {' < '.join(ranking(vals))}")
    out.append(f"The RMS over 0–100 s (the paper's metric) is dominated by the first seconds: "
               f"the climb from z = 0.45 m to the circle's start at 1 m and the x–y transient "
               f"it excites. The columns “t ≥ {STEADY_AFTER:g} s” give the tracking error "
               "after it" + (f"; ranked on them: {'; '.join(steady)}." if steady else "."))
    out.append("Effort and chattering columns matter for the sliding-mode rows: a lower RMS "
               "bought with more torque activity is not a free win. Chattering is the total "
               "variation of the commanded torques per second; it is dominated by the "
               "attitude loop's sign term, common to all rows.")
    return out


def mass_notes(rows: Sequence[Mapping], m_nom: float) -> list[str]:
    """What the adaptive network contributes when the controllers under-estimate the mass."""
    by = {r["key"]: r for r in rows}
    need = G * (PLANT_MASS / m_nom - 1.0)
    out = [f"With m_nom = {m_nom:g} kg for m = {PLANT_MASS:g} kg, hover needs an extra "
           f"g·(m/m_nom − 1) = {need:.3g} m/s² that the nominal model does not give: the PID's "
           "integrator can supply it, BS and SMC cannot (a steady z error remains, or is "
           "pushed down by the switching gain), and the ASMC must learn it in F̂_z."]
    act, off = by.get("asmc-active"), by.get("asmc-active-noadapt")
    if act is not None and "fhat_z_tail_mean" in act:
        fz = act["fhat_z_tail_mean"][0]
        share = 100 * fz / need
        out.append(f"ASMC `active` learned F̂_z = {fz:.3g} m/s² (mean over the last 20 s, "
                   f"{share:.0f} % of the need"
                   + ("; the tanh term carries the rest)." if share < 97 else ")."))
    if act is not None and off is not None:
        ch = ", ".join(f"e_{a} {off[f'rms_e{a}'][0]:.4g} → {act[f'rms_e{a}'][0]:.4g} m"
                       for a in AXES)
        out.append(f"The network's contribution (adaptation off → on, preset `active`): {ch}.")
    return out


def _attitude_rows(results, group) -> list[dict]:
    rows = []
    for att in ("mfismc", "pid"):
        r = next((r for r in results if r["group"] == group and r["attitude"] == att), None)
        if r is None and group == "attitude" and att == "mfismc":
            r = next((r for r in results if r["group"] == "table" and r["key"] == "asmc-paper"
                      and r["seed"] == 0), None)
        if r is None or "att_metrics" not in r:
            continue
        for a in ANGLES:
            s = r["att_metrics"][a]
            rows.append({"attitude controller": "MFISMC" if att == "mfismc" else "PID",
                         "angle": a, **s, "failed": r["failed"]})
    return rows


ATT_COLUMNS = ("attitude controller", "angle", "e0_deg", "band_deg", "settling_s",
               "steady_state_deg", "max_abs_last_deg", "overshoot_deg", "overshoot_pct",
               "max_abs_after_2s_deg", "failed")
ATT_HEADERS = {"e0_deg": "e(0) [°]", "band_deg": "band [°]", "settling_s": "settling [s]",
               "steady_state_deg": "steady-state |e| [°]",
               "max_abs_last_deg": "steady-state max |e| [°]", "overshoot_deg": "overshoot [°]",
               "overshoot_pct": "overshoot [% of e(0)]",
               "max_abs_after_2s_deg": "max |e| after 2 s [°]"}
NOISE_COLUMNS = ("attitude controller", "angle", "max_abs_deg", "max_abs_after_2s_deg",
                 "overshoot_deg", "overshoot_pct", "steady_state_deg", "failed")
NOISE_HEADERS = {**ATT_HEADERS, "max_abs_deg": "max |e| [°]"}


def _plot(results, out: Path, options: CompareOptions) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []

    def save(fig, name):
        tmp = out / f".{name}.tmp.png"
        fig.tight_layout()
        fig.savefig(tmp, dpi=110)
        plt.close(fig)
        os.replace(tmp, out / name)
        files.append(name)

    curves = [r for r in results if r["group"] == "table" and r["seed"] == 0 and "series" in r]
    if curves:
        fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
        for i, r in enumerate(curves):
            s = r["series"]
            for ax, a in zip(axes, AXES, strict=True):
                ax.plot(s["t"], s[f"e_{a}"], f"C{i}", lw=0.9, label=CONTROLLERS[r["key"]][0])
        for ax, a in zip(axes, AXES, strict=True):
            ax.set_ylabel(f"e_{a} [m]")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7, ncol=3)
        axes[0].set_title(f"Position errors (Fig. 3), {options.scenario}, MFISMC attitude loop")
        axes[-1].set_xlabel("t [s]")
        save(fig, "fig3_position_errors.png")

    def att_pair(group):
        pair = {}
        for att in ("mfismc", "pid"):
            r = next((r for r in results if r["group"] == group and r["attitude"] == att
                      and "series" in r), None)
            if r is None and group == "attitude" and att == "mfismc":
                r = next((r for r in results if r["group"] == "table" and r["seed"] == 0
                          and r["key"] == "asmc-paper" and "series" in r), None)
            if r is not None:
                pair[att] = r["series"]
        return pair

    labels = {"mfismc": "MFISMC", "pid": "PID"}
    for group, tag in (("attitude", ""), ("noise", "noise")):
        pair = att_pair(group)
        if not pair:
            continue
        zoom = 5.0
        if group == "attitude":
            fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), squeeze=False)
            for i, (att, s) in enumerate(pair.items()):
                for j, a in enumerate(ANGLES):
                    for col in (0, 1):
                        ax = axes[j, col]
                        sel = slice(None) if col == 0 else s["t"] <= zoom
                        ax.plot(s["t"][sel], np.degrees(s[a][sel]), f"C{i}", lw=0.9,
                                label=f"{labels[att]}")
                        ax.plot(s["t"][sel], np.degrees(s[f"{a}_sp"][sel]), f"C{i}", ls="--",
                                lw=0.7, alpha=0.8, label=f"set-point ({labels[att]} run)")
            for j, a in enumerate(ANGLES):
                axes[j, 0].set_ylabel(f"{a} [°]")
                for col in (0, 1):
                    axes[j, col].grid(alpha=0.3)
            axes[0, 0].legend(fontsize=7)
            axes[0, 0].set_title("Euler angles and raw set-points (Fig. 5)")
            axes[0, 1].set_title(f"first {zoom:g} s")
            axes[-1, 0].set_xlabel("t [s]")
            axes[-1, 1].set_xlabel("t [s]")
            save(fig, "fig5_attitude.png")
        fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), squeeze=False)
        for i, (att, s) in enumerate(pair.items()):
            for j, a in enumerate(ANGLES):
                for col in (0, 1):
                    sel = slice(None) if col == 0 else s["t"] <= zoom
                    axes[j, col].plot(s["t"][sel], np.degrees(s[f"e_{a}"][sel]), f"C{i}",
                                      lw=0.8, label=labels[att])
        for j, a in enumerate(ANGLES):
            axes[j, 0].set_ylabel(f"e_{a} [°]")
            for col in (0, 1):
                axes[j, col].grid(alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        title = ("Attitude errors (Fig. 6)" if group == "attitude" else
                 f"Attitude errors with noise std {options.noise_std:g} rad (Fig. 7)")
        axes[0, 0].set_title(title)
        axes[0, 1].set_title(f"first {zoom:g} s")
        axes[-1, 0].set_xlabel("t [s]")
        axes[-1, 1].set_xlabel("t [s]")
        save(fig, "fig6_attitude_errors.png" if not tag else "fig7_noise_attitude_errors.png")
    return files


def compare(options: CompareOptions) -> dict:
    """Fly every comparison run and write tables, figures and a report under ``options.out``.

    Returns
    -------
    dict
        ``table2`` (rows), ``attitude`` (rows), ``noise`` (rows or None), ``runs``
        (per-run metrics without signals), ``wall_time_s``, ``files``.
    """
    t_start = time.perf_counter()
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs_for(options)
    log(f"compare: {len(jobs)} flights ({options.scenario}"
        f"{', noise' if options.noise else ''}) in parallel processes")

    def progress(done, total, job):
        log(f"  compare {done}/{total}: {job.flight.label} done "
            f"({time.perf_counter() - t_start:.0f} s)")

    results = parallel_map(run_job, jobs, workers=options.workers, progress=progress)
    for r in results:
        if r["failed"]:
            log(f"compare: {r['key']} / {r['attitude']} / seed {r['seed']} FAILED: {r['failed']}")

    rows = _table2_rows(results, options)
    gains = baseline_gains_flown(options)
    if gains["stale"]:
        log(f"compare: WARNING: the FMUs' default gains of {', '.join(gains['stale'])} differ "
            "from baseline_gains.json; rebuild the FMUs")
    notes = [
        f"Scenario **{options.scenario}**"
        + (f" (every position controller believes m_nom = {options.m_nom_believed:g} kg, "
           f"the plant has {PLANT_MASS:g} kg)" if options.scenario == "mass-20" else "")
        + ": the assembly's circle, paper initial state and d1, MFISMC attitude loop for "
        "every row, Gauss–Seidel, 1 ms. ASMC rows: mean ± sd over RBF seeds "
        f"0…{options.seeds - 1}. Baselines: their FMUs' default parameters, the gains of "
        "`src/controller_fmu/data/baseline_gains.json` (`quadfmu tune-baselines`). The "
        "paper's columns are its Table 2 (nominal case).",
        gains_note(gains),
        *ranking_notes(rows, options.scenario, gains),
        *(mass_notes(rows, options.m_nom_believed) if options.scenario == "mass-20" else ()),
    ]
    write_table(rows, out / "table2.csv", out / "table2.md", TABLE2_COLUMNS,
                title=f"Table 2: RMS position errors, effort and chattering ({options.scenario})",
                notes=notes, headers=TABLE2_HEADERS)
    att_rows = _attitude_rows(results, "attitude")
    write_table(att_rows, out / "attitude.csv", out / "attitude.md", ATT_COLUMNS,
                title="Attitude comparison (Figs. 5–6): MFISMC vs attitude PID, ASMC position "
                      "loop",
                notes=[f"Errors against the raw set-points (SPEC §7). Settling: time after "
                       f"which |e| stays within max({options.settle_frac:g}·|e(0)|, "
                       f"{math.degrees(options.settle_floor):.3g}°); n/a = never within the "
                       f"band until the end. Steady state: mean |e| and max |e| over the last "
                       f"{options.ss_window:g} s. Overshoot: largest excursion past zero "
                       "opposite to e(0). The paper: MFISMC null steady-state error in "
                       "about 1 s, PID about 21 s and a remaining ψ error."],
                headers=ATT_HEADERS)
    noise_rows = None
    if options.noise:
        noise_rows = _attitude_rows(results, "noise")
        write_table(noise_rows, out / "noise.csv", out / "noise.md", NOISE_COLUMNS,
                    title=f"Measurement noise (Fig. 7): attitude noise std "
                          f"{options.noise_std:g} rad (variance {options.noise_std ** 2:.2g} "
                          "rad²)",
                    notes=["True attitude against the raw set-points; the controllers read "
                           "the noisy measurement. The paper: PID φ overshoot up to 15°, θ "
                           "error 1.3°; MFISMC θ error 0.8°, no overshoot."],
                    headers=NOISE_HEADERS)
    files = _plot(results, out, options)
    wall = time.perf_counter() - t_start
    runs = [{k: v for k, v in r.items() if k != "series"} for r in results]
    summary = {"options": asdict(options), "wall_time_s": wall, "table2": rows,
               "baseline_gains": gains,
               "attitude": att_rows, "noise": noise_rows, "runs": runs, "files": files}
    atomic_write_text(out / "compare.json",
                      json.dumps(summary, indent=2, default=_json_default) + "\n")
    _write_report(out, summary)
    log(f"compare: done in {wall:.0f} s wall; results in {out}")
    return summary


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def _write_report(out: Path, s: dict) -> None:
    o = s["options"]
    lines = [f"# quadfmu compare ({o['scenario']}{', noise' if o['noise'] else ''})", "",
             f"{len(s['runs'])} flights, wall time {s['wall_time_s']:.0f} s "
             f"(parallel processes; per flight "
             f"{np.mean([r['wall_s'] for r in s['runs']]):.1f} s on average).", ""]
    for name in ("table2.md", "attitude.md") + (("noise.md",) if o["noise"] else ()):
        text = (out / name).read_text(encoding="utf-8")
        lines += ["#" + text if text.startswith("# ") else text, ""]
    lines += [f"![{f}]({f})\n" for f in s["files"]]
    atomic_write_text(out / "report.md", "\n".join(lines))


# --------------------------------------------------------------------------- CLI


def _cmd(args) -> int:
    from orchestrator.study.verbs import new_out_dir

    out = Path(args.out) if args.out else new_out_dir(REPO / "results", "compare")
    try:
        opts = CompareOptions(out=str(out), seeds=args.seeds, noise=args.noise,
                              scenario=args.scenario, t_end=args.t_end,
                              assembly=args.assembly, fmu_dir=args.fmu_dir,
                              workers=args.workers, noise_std=args.noise_std)
    except ValueError as e:
        log(f"quadfmu: error: {e}")
        return 2
    s = compare(opts)
    print((out / "table2.md").read_text(encoding="utf-8").split("\n\n")[1])
    print(f"wrote {out}/table2.csv, table2.md, attitude.*, "
          f"{'noise.*, ' if opts.noise else ''}figures, report.md "
          f"({s['wall_time_s']:.0f} s wall)")
    return 1 if any(r["failed"] for r in s["runs"]) else 0


def register(subparsers) -> None:
    """Add the ``compare`` verb."""
    p = subparsers.add_parser(
        "compare",
        help="the paper's comparison: Table 2, Figs. 3, 5-7 (all controllers, same scenario)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    p.add_argument("--seeds", type=int, default=3, help="RBF seeds per ASMC preset")
    p.add_argument("--noise", action="store_true",
                   help="also fly the measurement-noise case of Fig. 7")
    p.add_argument("--noise-std", type=float, default=0.005,
                   help="attitude measurement noise std of --noise, rad")
    p.add_argument("--scenario", choices=SCENARIOS, default="nominal",
                   help="mass-20: controllers believe m_nom = 1.2 kg, plant 1.5 kg")
    p.add_argument("--t-end", type=float, default=None, help="end time, s (default: 100)")
    p.add_argument("--assembly", default=str(PAPER_ASSEMBLY), help="assembly file")
    p.add_argument("--fmu-dir", default=None, help="where to find the FMUs (default: fmus/)")
    p.add_argument("--workers", type=int, default=None, help="parallel processes")
    p.set_defaults(func=_cmd)

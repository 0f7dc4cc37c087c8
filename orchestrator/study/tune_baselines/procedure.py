"""``run(options, stop)``: the three stages of ``quadfmu tune-baselines``, the files they write.

Stage 1 (bandwidth grid) and stage 3 (selection and check) fly their gain sets side by
side on the executor, stage 2 runs one Nelder–Mead search per baseline on a worker each
(:mod:`orchestrator.study.tune_baselines` describes the procedure). Results come back
in job order, so the gains do not depend on the number of workers.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from orchestrator.cosim.files import atomic_write, atomic_write_json
from orchestrator.study.common import log
from orchestrator.study.executor import Executor
from orchestrator.study.tune_baselines.flights import (
    evaluate,
    gains_from_knobs,
    knobs_of,
    nelder_mead,
    scaled,
)
from orchestrator.study.tune_baselines.options import (
    KNOBS,
    LAWS,
    TUNING_FLIGHT,
    TuneOptions,
    placeholders,
)
from orchestrator.study.tune_baselines.report import plot_convergence, write_report


def run(options: TuneOptions, stop=None) -> dict:
    """Run the procedure of :mod:`orchestrator.study.tune_baselines`; write results under
    ``options.out`` (``stop``: the caller's stop object, read by every flight in this
    process).

    Returns
    -------
    dict
        ``gains`` (law -> gain dict chosen), ``summary`` (law -> scores before/after,
        choice), ``diff`` (lines comparing with the committed file), ``wall_time_s``.
    """
    t_start = time.perf_counter()
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    with Executor(workers=options.workers, scheduler=options.scheduler, stop=stop) as ex:
        grid = stage_grid(ex, options)
        nm = stage_nelder_mead(ex, options, grid)
        gains, summary = stage_select(ex, options, grid, nm)
    diff = write_gains(out, gains, summary, options)
    wall = time.perf_counter() - t_start
    result = {"options": options.as_written(), "tuning_flight": TUNING_FLIGHT, "gains": gains,
              "summary": summary, "diff": diff, "wall_time_s": wall, "grid": grid,
              "nelder_mead": nm, "updated_defaults": options.update_defaults}
    atomic_write_json(out / "tuning.json", result, sort_keys=False)
    write_report(out, result)
    plot_convergence(out, grid, nm)
    for line in diff:
        log(f"tune-baselines: {line}")
    log(f"tune-baselines: done in {wall:.0f} s; results in {out}")
    return result


def stage_grid(ex: Executor, options: TuneOptions) -> dict:
    """Stage 1: every baseline's placeholders time-scaled over the grid, all flights side by
    side; ``{law: [grid point results]}``."""
    grid_jobs, grid_meta = [], []
    for law in options.laws:
        for sxy in options.grid:
            for sz in options.grid:
                grid_jobs.append((law, scaled(law, sxy, sz), options.t_end, options.fmu_dir))
                grid_meta.append((law, sxy, sz))
    log(f"tune-baselines: stage 1, {len(grid_jobs)} grid flights of {options.t_end:g} s")
    grid_res = ex.map(
        evaluate, grid_jobs,
        progress=lambda d, n, _: (d % 20 == 0 or d == n) and log(f"  grid {d}/{n}"))
    grid = {law: [] for law in options.laws}
    for (law, sxy, sz), job, res in zip(grid_meta, grid_jobs, grid_res, strict=True):
        grid[law].append({"s_xy": sxy, "s_z": sz, "knobs": knobs_of(law, job[1]), **res})
    return grid


def stage_nelder_mead(ex: Executor, options: TuneOptions, grid: dict) -> dict:
    """Stage 2: Nelder–Mead from each baseline's best grid point, one worker per baseline;
    ``{law: evaluation history}``."""
    nm_jobs = []
    for law in sorted(options.laws, key=lambda k: -len(KNOBS[k])):  # longest first
        best = min(grid[law], key=lambda r: r["J"])
        nm_jobs.append((law, best["knobs"], options.t_end, options.fmu_dir,
                        options.fev_per_knob * len(KNOBS[law])))
        log(f"tune {law}: best grid point s_xy={best['s_xy']:g}, s_z={best['s_z']:g}, "
            f"J {best['J']:.6f} m; Nelder-Mead, {nm_jobs[-1][-1]} flights")
    return {r["law"]: r["history"] for r in ex.map(nelder_mead, nm_jobs)}


def stage_select(ex: Executor, options: TuneOptions, grid: dict, nm: dict
                 ) -> tuple[dict, dict]:
    """Stage 3: the best admissible gains (rounded as the file stores them) against the
    placeholders' raw score (no check), on the tuning horizon and on twice it.

    Returns
    -------
    (gains, summary) : tuple of dict
        Per law the chosen gains, and the scores and choice of :func:`_summary`.
    """
    fd, t2 = options.fmu_dir, 2.0 * options.t_end
    cand = {}
    for law in options.laws:
        p = placeholders(law)
        ph = next(r for r in grid[law] if r["s_xy"] == 1.0 and r["s_z"] == 1.0)
        best = min(grid[law] + nm[law], key=lambda r: r["J"])
        g = _round_gains(gains_from_knobs(law, p, best["knobs"]))
        cand[law] = {"placeholder": p, "tuned": g, "ph": ph}
    checks = [job for law, c in cand.items() for job in (
        (law, c["tuned"], options.t_end, fd, True),
        (law, c["placeholder"], options.t_end, fd, False),
        (law, c["tuned"], t2, fd, False), (law, c["placeholder"], t2, fd, False))]
    log(f"tune-baselines: stage 3, {len(checks)} check flights")
    check_res = ex.map(evaluate, checks)
    gains, summary = {}, {}
    for i, law in enumerate(cand):
        c = cand[law]
        after, j0, ck1, ck0 = check_res[4 * i: 4 * i + 4]
        beat = (after["failed"] is None and after["J"] < j0["J"]
                and ck1["failed"] is None and ck1["J"] <= ck0["J"])
        gains[law] = c["tuned"] if beat else _round_gains(c["placeholder"])
        summary[law] = _summary(beat, after, j0, ck1, ck0, c["ph"]["check"],
                                len(grid[law]) + len(nm[law]))
        log(f"tune {law}: J {j0['J']:.6f} -> {after['J']:.6f} m on {options.t_end:g} s, "
            f"{ck0['J']:.6f} -> {ck1['J']:.6f} m on {t2:g} s; check step: placeholders "
            f"{summary[law]['placeholder_check']}, tuned {summary[law]['tuned_check']}: "
            f"{summary[law]['choice']}")
    return gains, summary


def _summary(beat: bool, after: dict, j0: dict, ck1: dict, ck0: dict, phc: dict,
             evaluations: int) -> dict:
    """One baseline's line of the tuning summary (what the gains file records)."""
    return {
        "choice": "tuned" if beat else "placeholders kept (not beaten)",
        "J_placeholder": round(j0["J"], 7),
        "J_tuned": round(after["J"], 7),
        "J_placeholder_2x": round(ck0["J"], 7),
        "J_tuned_2x": round(ck1["J"], 7),
        "rms_placeholder": [round(j0[f"rms_e{a}"], 7) for a in "xyz"],
        "rms_tuned": [round(after[f"rms_e{a}"], 7) for a in "xyz"],
        "placeholder_check": "passed" if phc["ok"] else phc["failed"],
        "tuned_check": ("passed" if after["check"]["ok"] else after["check"]["failed"]),
        "evaluations": evaluations,
    }


def write_gains(out: Path, gains: dict, summary: dict, options: TuneOptions) -> list[str]:
    """``out/baseline_gains.json`` (and, with ``update_defaults``, the committed file):
    the committed gains with this run's merged in. Returns how the chosen gains differ
    from the committed ones (:func:`_diff`)."""
    committed = {}
    gf = Path(options.gains_file)
    if gf.exists():
        committed = json.loads(gf.read_text(encoding="utf-8")).get("gains", {})
    merged = {**committed, **gains}
    text = gains_file_text(merged, {**_committed_summary(gf), **summary}, options)
    atomic_write(out / "baseline_gains.json", text)
    if options.update_defaults:
        atomic_write(gf, text)
        log(f"tune-baselines: wrote {gf} (rebuild the FMUs to fly the new defaults)")
    return _diff(gains, committed)


def _round_gains(g: dict) -> dict:
    """Gains rounded to 6 significant digits (what the file stores)."""
    return {k: float(f"{v:.6g}") for k, v in g.items()}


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


def _committed_summary(path: Path) -> dict:
    if not path.exists():
        return {}
    return json.loads(path.read_text(encoding="utf-8")).get("tuning", {})


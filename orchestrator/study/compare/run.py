"""``compare(options)``: fly every flight of the comparison, then write its files."""

from __future__ import annotations

import time
from pathlib import Path

from orchestrator.cosim.files import atomic_write_json
from orchestrator.study.common import log
from orchestrator.study.compare.figures import plot
from orchestrator.study.compare.flights import jobs_for, run_job
from orchestrator.study.compare.options import CompareOptions
from orchestrator.study.compare.report import write_report, write_tables
from orchestrator.study.compare.tables import attitude_rows, baseline_gains_flown, table2_rows
from orchestrator.study.executor import Executor


def fly_all(options: CompareOptions, t_start: float, stop=None) -> list[dict]:
    """Every flight of :func:`~orchestrator.study.compare.flights.jobs_for` on the
    executor (results in job order, as flown one by one)."""
    jobs = jobs_for(options)
    log(f"compare: {len(jobs)} flights ({options.scenario}"
        f"{', noise' if options.noise else ''}); starting the executor")

    def progress(done, total, job):
        log(f"  compare {done}/{total}: {job.flight.label} done "
            f"({time.perf_counter() - t_start:.0f} s)")

    with Executor(workers=options.workers, scheduler=options.scheduler, stop=stop) as ex:
        log("compare: flying in this process" if ex.in_process
            else f"compare: flying on {ex.n_workers()} Dask workers")
        results = ex.map(run_job, jobs, progress=progress)
    for r in results:
        if r["failed"]:
            log(f"compare: {r['key']} / {r['attitude']} / seed {r['seed']} FAILED: {r['failed']}")
    return results


def compare(options: CompareOptions, stop=None) -> dict:
    """Fly every comparison run and write tables, figures and a report under ``options.out``
    (``stop``: the caller's stop object, read by every flight in this process).

    Returns
    -------
    dict
        ``table2`` (rows), ``attitude`` (rows), ``noise`` (rows or None), ``runs``
        (per-run metrics without signals), ``wall_time_s``, ``files``.
    """
    t_start = time.perf_counter()
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    results = fly_all(options, t_start, stop)
    rows = table2_rows(results)
    gains = baseline_gains_flown(options)
    if gains["stale"]:
        log(f"compare: WARNING: the FMUs' default gains of {', '.join(gains['stale'])} differ "
            "from baseline_gains.json; rebuild the FMUs")
    att_rows = attitude_rows(results, "attitude")
    noise_rows = attitude_rows(results, "noise") if options.noise else None
    write_tables(out, rows, att_rows, noise_rows, gains, options)
    files = plot(results, out, options)
    wall = time.perf_counter() - t_start
    runs = [{k: v for k, v in r.items() if k != "series"} for r in results]
    summary = {"options": options.as_written(), "wall_time_s": wall, "table2": rows,
               "baseline_gains": gains,
               "attitude": att_rows, "noise": noise_rows, "runs": runs, "files": files}
    atomic_write_json(out / "compare.json", summary, sort_keys=False)
    write_report(out, summary)
    log(f"compare: done in {wall:.0f} s wall; results in {out}")
    return summary

"""``quadfmu sweep``: run a study on Dask, resume it, or replay one of its runs.

Exit codes: 0 when the study completed (failed runs are results), 2 for a bad study
file or options (a message naming the file, key, value and rule; no traceback), 130
when interrupted (pending runs cancelled, what finished kept, written and reported).
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import time
from pathlib import Path

from orchestrator.cosim.files import atomic_write
from orchestrator.study.executor import ExecutorOptions
from orchestrator.study.sweep.model import METRICS, StudyError
from orchestrator.study.sweep.parse import dumps_study, load_study, with_overrides

__all__ = ["cmd_sweep", "register"]


def _err(msg: str) -> int:
    print(f"quadfmu sweep: error: {msg}", file=sys.stderr)
    return 2


def register(sub) -> None:
    """Add the ``sweep`` verb to the CLI's subparsers."""
    p = sub.add_parser(
        "sweep", help="Monte Carlo robustness study or parameter sweep on Dask (study TOML)",
        description="Fly every variant of a study on every draw, on a LocalCluster or a "
                    "Dask scheduler; write runs.csv, runs.parquet, report.md into --out.")
    p.add_argument("study", nargs="?", default=None,
                   help="study file (TOML); with --resume, default DIR/study.toml")
    p.add_argument("--out", required=True, help="output folder DIR")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the number of cores; "
                        "1 runs in this process)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://HOST:PORT, tls://...)")
    p.add_argument("--runs", type=int, default=None, help="keep only the first N draws")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the FMUs (default: the assembly's fmu_dir)")
    p.add_argument("--t-end", type=float, default=None, help="flight length, s")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in DIR (the study must equal DIR/study.toml)")
    p.add_argument("--replay", metavar="DIR", default=None,
                   help="re-fly one run of the study in DIR (with --run) into --out")
    p.add_argument("--run", metavar="RUN_ID", default=None, help="run id to replay")
    p.set_defaults(func=cmd_sweep)


def _first_difference(a, b) -> str:
    for f in dataclasses.fields(a):
        if f.compare and getattr(a, f.name) != getattr(b, f.name):
            return f.name
    return "?"


def _failed_row(spec, error) -> dict:
    row = {"run_id": spec.run_id, "draw": spec.draw, "variant": spec.variant}
    row.update(dict(spec.params))
    row.update({k: math.nan for k in METRICS})
    reason = f"{type(error).__name__}: {error}".replace("\n", " | ")[:1000]
    row.update({"status": "failed", "reason": reason, "wall_s": math.nan,
                "worker": "unknown", "host": "unknown"})
    return row


def _progress(total: int, initial: int):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, file=sys.stderr, unit="run", smoothing=0.1,
                mininterval=0.5, dynamic_ncols=True)


def cmd_sweep(args) -> int:
    """Run the verb (see the module docstring); returns the exit code."""
    if args.replay is not None:
        return _replay(args)
    if args.run is not None:
        return _err("--run goes with --replay DIR")
    out = Path(args.out)
    stored = out / "study.toml"
    from orchestrator.study.sweep.plan import make_plan

    try:
        source = args.study
        if source is None:
            if not args.resume:
                return _err("give a study file (or --resume with --out DIR)")
            source = stored
        study = with_overrides(load_study(source), runs=args.runs, t_end=args.t_end,
                               fmu_dir=args.fmu_dir)
        options = ExecutorOptions(workers=args.workers, scheduler=args.scheduler)
        plan = make_plan(study)
        if args.resume:
            if not stored.is_file():
                return _err(f"--resume: {stored} does not exist (nothing to resume)")
            old = load_study(stored)
            if old != study:
                key = _first_difference(old, study)
                return _err(f"--resume: {source} (with the options given) differs from "
                            f"{stored} in {key!r}: {getattr(study, key)!r} vs "
                            f"{getattr(old, key)!r}; resume with the same study and options")
        elif (out / "runs.csv").exists():
            return _err(f"{out} already holds a study (runs.csv); use --resume or another --out")
    except StudyError as exc:
        return _err(str(exc))
    except ValueError as exc:
        return _err(str(exc))
    return _execute(plan, options, out, resume=args.resume)


def _execute(plan, options, out: Path, resume: bool) -> int:
    from orchestrator.cosim import master
    from orchestrator.study.executor import Executor
    from orchestrator.study.sweep import journal
    from orchestrator.study.sweep.fmucache import FMUCachePlugin
    from orchestrator.study.sweep.report import write_report
    from orchestrator.study.sweep.runone import run_one

    study = plan.study
    out.mkdir(parents=True, exist_ok=True)
    names = journal.columns(plan)
    specs = plan.specs()
    wanted = {s.run_id for s in specs}
    rows = [journal.normalise(r) for r in journal.read_rows(out / "runs.csv", names)
            if r["run_id"] in wanted] if resume else []
    if not resume:
        atomic_write(out / "study.toml", dumps_study(study))
    done = {r["run_id"] for r in rows}
    todo = [s for s in specs if s.run_id not in done]
    variants = [v.name for v in study.variants]
    t0 = time.perf_counter()
    interrupted = False
    finished = 0
    bar = None
    with journal.Journal(out / "runs.csv", names, journal.sort_rows(rows, variants)) as jr:
        try:
            if resume:
                print(f"resuming: {len(done)} runs done, {len(todo)} to fly", file=sys.stderr)
            with Executor(options=options, plugins=[FMUCachePlugin(plan.files)]) as ex:
                link = ex.dashboard_link
                where = "this process" if ex.in_process else f"{ex.n_workers()} Dask workers"
                print(f"{len(todo)} runs on {where}"
                      + (f"; dashboard: {link}" if link else ""), file=sys.stderr)
                bar = _progress(len(specs), len(done))
                failed = sum(r["status"] != "ok" for r in rows)
                for i, outcome in ex.as_completed(run_one, todo, key="sweep"):
                    if outcome.ok:
                        row = outcome.value
                    elif _is_cancel(outcome.error):
                        continue
                    else:
                        row = _failed_row(todo[i], outcome.error)
                    row = journal.normalise(row)
                    jr.write(row)
                    rows.append(row)
                    finished += 1
                    failed += row["status"] != "ok"
                    bar.set_postfix_str(f"done {len(rows)}, failed {failed}", refresh=False)
                    bar.update(1)
        except (KeyboardInterrupt, master.Interrupted) as exc:  # docs/cosim.md, Interruptions
            interrupted = getattr(exc, "signal", signal.SIGINT)
        finally:
            if bar is not None:
                bar.close()
    final = journal.sort_rows(rows, variants)
    journal.write_final(final, names, out)
    wall = time.perf_counter() - t0
    write_report(plan, final, out, {"wall_s": wall, "interrupted": interrupted,
                                    "cancelled": len(todo) - finished})
    n_failed = sum(r["status"] != "ok" for r in final)
    if interrupted:
        print(f"interrupted: {len(final)} finished, {len(specs) - len(final)} cancelled; "
              f"--resume {out} flies the rest", file=sys.stderr)
        return 128 + interrupted
    print(f"wrote {out}/runs.csv, runs.parquet, report.md: {len(final)} runs "
          f"({n_failed} failed) in {wall:.1f} s")
    return 0


def _is_cancel(error) -> bool:
    from concurrent.futures import CancelledError

    return isinstance(error, CancelledError | KeyboardInterrupt) or \
        type(error).__name__ in ("FutureCancelledError", "CancelledError")


def _replay(args) -> int:
    from orchestrator.cosim import master, record
    from orchestrator.study import report
    from orchestrator.study.sweep import journal
    from orchestrator.study.sweep.fmucache import install
    from orchestrator.study.sweep.plan import make_plan
    from orchestrator.study.sweep.runone import fly, metrics_of

    if args.run is None:
        return _err("--replay DIR needs --run RUN_ID")
    src = Path(args.replay)
    try:
        plan = make_plan(load_study(src / "study.toml"))
    except StudyError as exc:
        return _err(str(exc))
    spec = plan.find(args.run)
    if spec is None:
        return _err(f"{src}/study.toml: --run = {args.run!r}: no such run in the study")
    install(plan.files)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    failed = None
    try:
        rec = fly(spec)
    except master.SimulationError as exc:
        failed, rec = exc, exc.result
    wall = time.perf_counter() - t0
    record.write_csv(rec, out / "result.csv")
    info = {"assembly": f"{plan.study.name}: {spec.run_id}", "wall_time_s": wall,
            "run_id": spec.run_id, "failed": str(failed) if failed else None}
    report.simulate_report(rec, out, info)
    mine = metrics_of(rec) if failed is None else {k: math.nan for k in METRICS}
    rows = {r["run_id"]: r for r in journal.read_rows(src / "runs.csv")}
    row = rows.get(spec.run_id)
    if row is not None:
        same = all(_same(mine[k], float(row[k])) for k in METRICS)
        print(f"replayed {spec.run_id}: metrics {'equal' if same else 'DIFFER from'} "
              f"its row in {src}/runs.csv")
    print(f"wrote {out}/result.csv, metrics.json, report.md ({len(rec)} rows, {wall:.1f} s)")
    return 0


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))

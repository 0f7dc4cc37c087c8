"""``quadfmu sweep``: run a study on Dask, resume it, or replay one of its runs.

Exit codes: 0 when the study completed (failed runs are results), 2 for a bad study
file or options (a message naming the file, key, value and rule; no traceback; checked
before anything is written), 3 when runs were lost (a scheduler or its connection lost,
a worker's FMU cache failing its digest: every finished row kept, the ``--resume``
command printed), 130 when interrupted (pending runs cancelled, what finished kept,
written and reported).

The verb's options are the fields of :class:`SweepOptions` (flags, defaults and help
texts from there; the study file is the one positional argument); :func:`run` does the
work.
"""

from __future__ import annotations

import dataclasses
import math
import shlex
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import orchestrator.study.sweep.journal as journal
from orchestrator.cosim.files import atomic_write
from orchestrator.study.executor import ExecutorOptions, check_scheduler, is_cancelled
from orchestrator.study.sweep.fmucache import max_bytes
from orchestrator.study.sweep.model import METRICS, StudyError
from orchestrator.study.sweep.parse import dumps_study, load_study, with_overrides
from orchestrator.study.verbs import add_options, option, options_from_args

__all__ = ["SweepOptions", "cmd_sweep", "register", "run"]


def _err(msg: str) -> int:
    print(f"quadfmu sweep: error: {msg}", file=sys.stderr)
    return 2


@dataclass(frozen=True)
class SweepOptions:
    """What ``quadfmu sweep`` flies, resumes or replays, and where.

    Attributes
    ----------
    out : str
        The study's folder (``--out DIR``).
    study : str or None
        The study file, or a packaged study's name (with ``resume``: default
        ``DIR/study.toml``).
    workers, scheduler :
        A LocalCluster of that many processes (1: this process), or a running scheduler.
    runs : int or None
        Keep only the first N draws.
    fmu_dir : str or None
    t_end : float or None
        The flight length, s (overrides the study's).
    resume : bool
    replay, run : str or None
        Re-fly run ``run`` of the study in folder ``replay`` into ``out``.
    """

    out: str = option(help="output folder DIR", required=True)
    study: str | None = None
    workers: int | None = option(None, "LocalCluster worker processes (default: the number "
                                 "of cores; 1 runs in this process)", type=int)
    scheduler: str | None = option(None, "address of a running Dask scheduler "
                                   "(tcp://HOST:PORT, tls://...)")
    runs: int | None = option(None, "keep only the first N draws", type=int)
    fmu_dir: str | None = option(None, "folder of the FMUs (default: the assembly's fmu_dir)")
    t_end: float | None = option(None, "flight length, s", type=float)
    resume: bool = option(False, "continue the study in DIR (the study must equal "
                          "DIR/study.toml)")
    replay: str | None = option(None, "re-fly one run of the study in DIR (with --run) into "
                                "--out", metavar="DIR")
    run: str | None = option(None, "run id to replay", metavar="RUN_ID")


def register(sub) -> None:
    """Add the ``sweep`` verb to the CLI's subparsers."""
    p = sub.add_parser(
        "sweep", help="Monte Carlo robustness study or parameter sweep on Dask (study TOML)",
        description="Fly every variant of a study on every draw, on a LocalCluster or a "
                    "Dask scheduler; write runs.csv, runs.parquet, report.md into --out.")
    p.add_argument("study", nargs="?", default=None,
                   help="study file (TOML), or a packaged study's name (robust_table2); "
                        "with --resume, default DIR/study.toml")
    add_options(p, SweepOptions)
    p.set_defaults(func=cmd_sweep)


def _first_difference(a, b) -> str:
    for f in dataclasses.fields(a):
        if f.compare and getattr(a, f.name) != getattr(b, f.name):
            return f.name
    return "?"


def _no_dashboard(ex) -> str:
    """What the progress line says when a LocalCluster serves no dashboard (no bokeh)."""
    from orchestrator.study.executor import dashboard_available

    if ex.in_process or ex.options.scheduler is not None or dashboard_available():
        return ""
    return "; no dashboard (it needs bokeh: pip install \"quadfmu[dashboard]\")"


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


def cmd_sweep(args, stop=None) -> int:
    """Run ``quadfmu sweep`` from its flags (``stop``: the CLI's stop object)."""
    return run(options_from_args(SweepOptions, args, study=args.study), stop=stop)


def run(options: SweepOptions, stop=None) -> int:
    """Run the verb (see the module docstring); returns the exit code.

    The output folder is locked first (one writer per folder, docs/cosim.md, Output
    files): a second ``sweep`` or ``simulate`` into it is refused, naming the process.
    ``stop`` (the caller's stop object) is read by the runs flown in this process."""
    from orchestrator.cosim.files import OutputBusy, OutputLock

    try:
        lock = OutputLock(Path(options.out), "sweep").acquire()
    except OutputBusy as exc:
        return _err(str(exc))
    except OSError as exc:
        return _err(f"--out {options.out}: cannot write there ({exc.strerror or exc})")
    try:
        return _sweep(options, stop)
    finally:
        lock.release()


def _sweep(args: SweepOptions, stop) -> int:
    if args.replay is not None:
        return _replay(args, stop)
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
        else:
            from orchestrator.resources import ResourceError, study_file

            try:  # a path, or a packaged study's name (robust_table2)
                source = study_file(source)
            except ResourceError as exc:
                return _err(str(exc))
        study = with_overrides(load_study(source), runs=args.runs, t_end=args.t_end,
                               fmu_dir=args.fmu_dir)
        options = ExecutorOptions(workers=args.workers, scheduler=args.scheduler)
        max_bytes()  # $QUADFMU_FMU_CACHE_MAX_BYTES, checked here rather than on the workers
        plan = make_plan(study, progress=_planning(len(study.variants)))
        plan.check_first_draw()
        rows = []
        if args.resume:
            if not stored.is_file():
                return _err(f"--resume: {stored} does not exist (nothing to resume)")
            old = load_study(stored)
            if old != study:
                key = _first_difference(old, study)
                return _err(f"--resume: {source} (with the options given) differs from "
                            f"{stored} in {key!r}: {getattr(study, key)!r} vs "
                            f"{getattr(old, key)!r}; resume with the same study and options")
            problem = _changed_since(stored, plan)
            if problem:
                return _err(f"--resume: {problem}")
            rows = journal.read_journal(out / "runs.csv", journal.columns(plan),
                                        known=lambda rid: plan.locate(rid) is not None)
        elif (out / "runs.csv").exists():
            return _err(f"{out} already holds a study (runs.csv); use --resume or another --out")
        check_scheduler(options.scheduler)  # before anything is written
    except journal.JournalError as exc:
        return _err(f"--resume: {exc}")
    except StudyError as exc:
        return _err(str(exc))
    except ValueError as exc:
        return _err(str(exc))
    return _execute(plan, options, out, resume=args.resume, rows=rows, stop=stop)


#: The first line of a study.toml that quadfmu wrote: the study's digest (Plan.digest).
DIGEST_LINE = "# quadfmu study digest: sha256:"


def _changed_since(stored: Path, plan) -> str | None:
    """Why ``stored`` (a study folder's study.toml) is not the study ``plan`` resolves,
    by the digest its first line records (None: it is)."""
    try:
        first = stored.read_text(encoding="utf-8").partition("\n")[0]
    except (OSError, UnicodeDecodeError) as exc:
        return f"{stored}: cannot read it ({exc})"
    if not first.startswith(DIGEST_LINE):
        return (f"{stored}: its first line records no study digest ({DIGEST_LINE}...), so "
                "its runs cannot be told to belong to this study; start the study afresh "
                "in another --out")
    recorded = first[len(DIGEST_LINE):].strip()
    now = plan.digest()
    if recorded == now:
        return None
    return (f"{stored}: the resolved study or its FMUs changed since the study began "
            f"(digest {recorded[:12]}... recorded, {now[:12]}... now: an edited study.toml, "
            "assembly or rebuilt FMUs); the rows in runs.csv belong to the study as it was: "
            "resume refused (fly the changed study into another --out)")


def _planning(n_variants: int):
    """A progress callback for make_plan on a study of many variants (None otherwise)."""
    if n_variants < PLAN_PROGRESS_FROM:
        return None
    bar = {}

    def progress(done: int, total: int) -> None:
        if not bar:
            from tqdm import tqdm

            bar["t"] = tqdm(total=total, file=sys.stderr, unit="variant", mininterval=0.5,
                            desc="planning", dynamic_ncols=True)
        bar["t"].update(1)
        if done == total:
            bar["t"].close()
    return progress


#: A study of this many variants shows its planning's progress.
PLAN_PROGRESS_FROM = 50


def _execute(plan, options, out: Path, resume: bool, rows: list, stop=None) -> int:
    """Fly the runs not in ``rows`` (the journal's finished rows); see the module docstring.

    Nothing is written before the executor is up (a LocalCluster started, a scheduler
    connected): a study that cannot start leaves no study.toml or runs.csv behind.
    """
    from orchestrator.cosim import master
    from orchestrator.study.executor import Executor
    from orchestrator.study.sweep.fmucache import FMUCachePlugin
    from orchestrator.study.sweep.report import write_report
    from orchestrator.study.sweep.runone import run_one

    study = plan.study
    names = journal.columns(plan)
    rows = [journal.normalise(r) for r in rows]
    done = {r["run_id"] for r in rows}
    total = plan.n_runs
    n_todo = total - len(done)
    todo = plan.specs(skip=done)  # a generator: laid out as the runs are submitted
    variants = [v.name for v in study.variants]
    t0 = time.perf_counter()
    interrupted = False
    finished = 0
    lost: dict = {}  # reason: count (runs that did not finish, not results)
    bar = jr = None
    try:
        with Executor(options=options, plugins=[FMUCachePlugin(plan.files)], stop=stop) as ex:
            out.mkdir(parents=True, exist_ok=True)
            if not resume:
                atomic_write(out / "study.toml",
                             f"{DIGEST_LINE}{plan.digest()}\n" + dumps_study(study))
            jr = journal.Journal(out / "runs.csv", names, journal.sort_rows(rows, variants))
            if resume:
                print(f"resuming: {len(done)} runs done, {n_todo} to fly", file=sys.stderr)
            link = ex.dashboard_link
            where = "this process" if ex.in_process else f"{ex.n_workers()} Dask workers"
            print(f"{n_todo} runs on {where}" + (f"; dashboard: {link}" if link else
                                                 _no_dashboard(ex)), file=sys.stderr)
            bar = _progress(total, len(done))
            failed = sum(r["status"] != "ok" for r in rows)
            current: dict = {}
            for i, outcome in ex.as_completed(run_one, _remember(todo, current), key="sweep"):
                spec = current.pop(i)
                if outcome.ok:
                    row = outcome.value
                else:
                    if not _is_flight_failure(outcome.error):
                        why = _lost_reason(outcome.error)
                        lost[why] = lost.get(why, 0) + 1
                        continue
                    row = _failed_row(spec, outcome.error)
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
        if jr is not None:
            jr.close()
    if jr is None:  # stopped while the executor started: nothing was written
        print("interrupted before any run: nothing written", file=sys.stderr)
        return 128 + interrupted
    final = journal.sort_rows(rows, variants)
    journal.write_final(final, names, out)
    wall = time.perf_counter() - t0
    missing = total - len(final)
    resume_cmd = f"quadfmu sweep --out {shlex.quote(str(out))} --resume"
    write_report(plan, final, out, {"wall_s": wall, "interrupted": interrupted,
                                    "cancelled": n_todo - finished,
                                    "lost": 0 if interrupted else missing,
                                    "lost_reasons": lost, "resume": resume_cmd})
    n_failed = sum(r["status"] != "ok" for r in final)
    if interrupted:
        print(f"interrupted: {len(final)} finished, {missing} cancelled; "
              f"--resume {out} flies the rest ({resume_cmd})", file=sys.stderr)
        return 128 + interrupted
    if missing:
        reasons = "; ".join(f"{n} × {why}" for why, n in lost.items()) or "not flown"
        print(f"quadfmu sweep: {missing} of {total} runs were lost, not flown to the end "
              f"({reasons}). Every finished row is kept in {out}/runs.csv "
              f"({len(final)} runs, {n_failed} failed). Fly the rest with:\n  {resume_cmd}",
              file=sys.stderr)
        return LOST
    print(f"wrote {out}/runs.csv, runs.parquet, report.md: {len(final)} runs "
          f"({n_failed} failed) in {wall:.1f} s")
    return 0


#: The exit status of a study that lost runs (a scheduler or its connection lost, a
#: worker's FMU cache that fails its digest, ...): what finished is kept, ``--resume``
#: flies the rest.
LOST = 3


def _remember(specs, current: dict):
    """Yield ``specs``, keeping the ones submitted and not yet done in ``current``
    (index in the stream, as :meth:`Executor.as_completed` yields it: spec)."""
    for i, spec in enumerate(specs):
        current[i] = spec
        yield spec


def _is_flight_failure(error) -> bool:
    """A task error that is the run's result (a run that kills its worker every time it
    is tried, Dask's ``KilledWorker``), not a run lost to the machinery."""
    return type(error).__name__ == "KilledWorker"


def _lost_reason(error) -> str:
    if is_cancelled(error):
        return "cancelled by the scheduler (its connection was lost)"
    text = f"{type(error).__name__}: {error}".replace("\n", " | ")
    return text if len(text) <= 300 else text[:297] + "..."


def _replay(args: SweepOptions, stop=None) -> int:
    from orchestrator.cosim import master, record
    from orchestrator.study import report
    from orchestrator.study.sweep.fmucache import FMUCacheError, install
    from orchestrator.study.sweep.plan import make_plan
    from orchestrator.study.sweep.runone import fly, metrics_of

    if args.run is None:
        return _err("--replay DIR needs --run RUN_ID")
    src = Path(args.replay)
    out = Path(args.out)
    if _same_folder(src, out):
        return _err(f"--out {out} is the study's own folder (--replay {src}): the replay "
                    "would replace the study's report.md; give another --out")
    try:
        plan = make_plan(load_study(src / "study.toml"))
        problem = _changed_since(src / "study.toml", plan)
        if problem:
            return _err(f"--replay: {problem}")
        journal_rows = journal.read_journal(src / "runs.csv", journal.columns(plan))
    except journal.JournalError as exc:
        return _err(f"--replay: {exc}")
    except StudyError as exc:
        return _err(str(exc))
    spec = plan.find(args.run)
    if spec is None:
        return _err(f"{src}/study.toml: --run = {args.run!r}: no such run in the study")
    if spec.invalid:
        return _err(f"{src}/study.toml: --run = {args.run!r}: cannot fly: {spec.invalid}")
    install(plan.files)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    failed = None
    try:
        rec = fly(spec, stop)
    except master.SimulationError as exc:
        failed, rec = exc, exc.result
    except FMUCacheError as exc:
        print(f"quadfmu sweep: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    record.write_csv(rec, out / "result.csv")
    info = {"assembly": f"{plan.study.name}: {spec.run_id}", "wall_time_s": wall,
            "run_id": spec.run_id, "failed": str(failed) if failed else None}
    report.simulate_report(rec, out, info, plan=_report_plan(spec))
    mine = metrics_of(rec) if failed is None else {k: math.nan for k in METRICS}
    rows = {r["run_id"]: r for r in journal_rows}
    row = rows.get(spec.run_id)
    if row is not None:
        same = all(_same(mine[k], float(row[k])) for k in METRICS)
        print(f"replayed {spec.run_id}: metrics {'equal' if same else 'DIFFER from'} "
              f"its row in {src}/runs.csv")
    print(f"wrote {out}/result.csv, metrics.json, report.md ({len(rec)} rows, {wall:.1f} s)")
    return 0


def _report_plan(spec):
    """What the replayed run's report says flew (controllers, the paper's row or why
    none): :func:`orchestrator.study.report.metrics_plan` of the run's assembly."""
    from orchestrator.cosim import master
    from orchestrator.study import report
    from orchestrator.study.sweep.runone import build_assembly

    options = master.RunOptions(params=dict(spec.params) or None)
    return report.metrics_plan(master.prepare(build_assembly(spec), options))


def _same_folder(a: Path, b: Path) -> bool:
    """True when ``a`` and ``b`` are one folder (through links too)."""
    try:
        return a.resolve() == b.resolve() or (b.exists() and a.exists() and a.samefile(b))
    except OSError:
        return False


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))

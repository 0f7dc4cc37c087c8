"""``quadfmu``: one verb per job, each a thin call into the library."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from orchestrator.study import VERBS
from orchestrator.study.common import FMU_DIR, PAPER_ASSEMBLY
from orchestrator.study.verbs import (
    RESULTS,
    add_run_arguments,
    apply_swaps,
    new_out_dir,
    parse_sets,
    usage_error,
)

DEFAULT_ASSEMBLY = PAPER_ASSEMBLY


# -- build ------------------------------------------------------------------
def cmd_build(args) -> int:
    from orchestrator.fmubuild import build, loader
    from orchestrator.resources import source_tree_refusal

    if args.out is None:
        refusal = source_tree_refusal("build (into fmus/)", "give --out DIR to build the "
                                      "FMUs there")
        if refusal:
            return usage_error(refusal)
    out = Path(args.out) if args.out is not None else FMU_DIR
    try:
        if args.loader:
            refusal = source_tree_refusal("build --loader (into orchestrator/fmubuild/loader/)",
                                          "the loader is recompiled in a checkout only")
            if refusal:
                return usage_error(refusal)
            rec = loader.compile_loader()
            print(f"compiled {loader.BINARY} ({rec['compiler']}; sha256 "
                  f"{rec['binary_sha256'][:16]}); commit it with {loader.RECORD.name}")
        loader.committed_binary()  # refuse a stale loader before building anything
    except loader.LoaderError as e:
        print(f"quadfmu build: {e}", file=sys.stderr)
        return 1
    paths = build.build_all(out, names=args.only or None,
                            progress=lambda p: print(f"built {p}"))
    bad = 0
    for p in paths:
        msgs = build.validate(p)
        if msgs:
            bad += 1
            print(f"{p.name}: fmpy validation: {'; '.join(msgs)}", file=sys.stderr)
    print(f"{len(paths)} FMUs in {out} ({'all validate clean' if not bad else f'{bad} invalid'})")
    return 1 if bad else 0


# -- info -------------------------------------------------------------------
def cmd_info(args) -> int:
    from orchestrator.cosim.info import describe

    path = Path(args.fmu)
    if not path.exists() and (FMU_DIR / path).exists():
        path = FMU_DIR / path
    if not path.exists() and (FMU_DIR / f"{args.fmu}.fmu").exists():
        path = FMU_DIR / f"{args.fmu}.fmu"
    if not path.exists():
        return usage_error(f"no FMU at {args.fmu} (nor in {FMU_DIR})")
    if not path.is_file():
        return usage_error(f"{path}: a folder, not an .fmu file")
    from orchestrator.cosim.fmu import FMUFormatError

    try:
        text = describe(path)
    except (FMUFormatError, OSError) as e:
        return usage_error(str(e))
    print(text)
    return 0


# -- simulate ---------------------------------------------------------------
def _prepare_simulation(args):
    """Load, swap, override and check the assembly; decide the metrics (before the run)."""
    from orchestrator.cosim import master
    from orchestrator.cosim.load import load_assembly
    from orchestrator.study import report

    a = load_assembly(args.assembly, check=False)
    a = apply_swaps(a, args.position, args.attitude)
    sets = parse_sets(args.set)
    if sets:
        a = a.with_parameters(sets, origin="--set")
    options = master.RunOptions(t_end=args.t_end, step=args.dt,
                                ordering=args.ordering, fmu_dir=args.fmu_dir)
    checked = master.prepare(a, options)
    return checked, report.metrics_plan(checked)


#: Bytes of record that ``simulate`` holds for its metrics and figures: the paper's 100 s
#: run (about 46 MB) is held whole, so its metrics are exact; a longer run's report is
#: computed on every n-th row (said in report.md and metrics.json); result.csv holds every
#: row.
REPORT_BUDGET = 64 * 2**20

_FIGURES = ("signals.png", "path3d.png", "position_errors.png", "euler_angles.png",
            "attitude_errors.png", "actuation.png")



class _Tee:
    """The sink of a ``simulate`` run: every chunk to result.csv, every n-th row kept
    for the report.

    The kept rows go into one array allocated before the run (``rows`` is the run's row
    count), so that the report's record is never held twice; a record with String
    columns, whose width grows with the values, keeps a list of chunks instead.
    """

    def __init__(self, stream, every: int, dtype, rows: int):
        import numpy as np

        self.stream = stream
        self.every = every
        self.dtype = dtype
        self.rows = 0
        self.kept: list = []
        fixed = all(dtype[n].kind != "U" for n in dtype.names)
        self.buffer = np.empty(-(-rows // every), dtype=dtype) if fixed else None
        self.n_kept = 0

    def __call__(self, chunk) -> None:
        self.stream.write(chunk)
        first = (-self.rows) % self.every
        self.rows += len(chunk)
        rows = chunk[first::self.every]
        if self.buffer is None:
            self.kept.append(rows.copy())
            return
        end = min(self.n_kept + len(rows), len(self.buffer))
        self.buffer[self.n_kept:end] = rows[:end - self.n_kept]
        self.n_kept = end

    def record(self):
        """The rows kept, as one structured array."""
        import numpy as np

        if self.buffer is not None:
            return self.buffer[:self.n_kept]
        if not self.kept:
            return np.empty(0, dtype=self.dtype)
        widest = max((c.dtype for c in self.kept), key=lambda d: d.itemsize)
        return np.concatenate([c.astype(widest, copy=False) for c in self.kept])


def _check_out(out: Path) -> str | None:
    """Why ``--out`` cannot hold the run's files (None: it can); creates the folder."""
    import tempfile

    for parent in (out, *out.parents):
        if parent.exists() and not parent.is_dir():
            what = "is" if parent == out else f"lies under {parent}, which is"
            return f"--out {out}: {what} a file, not a folder; --out must be a writable folder"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        return (f"--out {out}: cannot write there ({e.strerror or e}); --out must be a "
                "writable folder")
    return None


def _run_simulation(checked, out: Path, flag, tees: list):
    """Run, streaming result.csv; returns (record for the report, every, rows written,
    outcome or None, SimulationError or None)."""
    from orchestrator.cosim import master, record

    every = max(1, -(-master.record_bytes(checked) // REPORT_BUDGET))
    dtype = master.record_dtype(checked)
    stream = record.CSVStream(out / "result.csv", dtype.names)
    tee = _Tee(stream, every, dtype, checked.n_steps + 1)
    tees.append(tee)
    try:
        outcome = master.execute(checked, progress=True, stop=flag, sink=tee, keep=False)
        failed = None
    except master.SimulationError as e:
        outcome, failed = None, e
    finally:
        stream.close()
    return tee.record(), every, stream.rows, outcome, failed


def _run_info(args, checked, wall, outcome, failed) -> dict:
    info = {"assembly": str(args.assembly), "wall_time_s": wall, "ordering": args.ordering,
            "failed": str(failed) if failed else None,
            # the file each component flew (docs/cosim.md, FMU look-up)
            "fmus": {c: str(checked.infos[c].path) for c in checked.assembly.component_names}}
    if outcome is not None and outcome.warnings:
        info["warnings"] = len(outcome.warnings)
        info["warning_messages"] = [str(w) for w in outcome.warnings]
    if outcome is not None and outcome.ended_by:
        info["ended_by"], info["ended_at"] = outcome.ended_by, outcome.ended_at
    return info


def cmd_simulate(args) -> int:
    """``quadfmu simulate``; SIGINT and SIGTERM stop the run at the next step."""
    from orchestrator import signals
    from orchestrator.cosim import master

    flag = master.StopFlag()
    tees: list = []

    def second(signum):
        for tee in tees:
            tee.stream.close()
        print(f"quadfmu: {signals.signal_name(signum)} again: stopped at once",
              file=sys.stderr)

    with signals.stop_on_signals(flag, on_second=second):
        try:
            return _simulate(args, flag, tees)
        except OSError as e:
            return _write_failure("simulate", e)


def _write_failure(verb: str, e: OSError) -> int:
    """The system refused the verb something during its work (a full disk, a file size
    limit, a folder made read-only meanwhile, a scheduler out of reach): the reason and
    the file, no traceback, exit 1. Bad input is refused before the work starts (exit 2)."""
    where = f": {e.filename}" if e.filename else ""
    print(f"quadfmu: {verb}: {e.strerror or e}{where}; what was written before stays",
          file=sys.stderr)
    return 1


def _interrupted(flag, at) -> int:
    from orchestrator import signals

    name = signals.signal_name(flag.signal)
    print(f"quadfmu: interrupted ({name}) at t = {at!r} s", file=sys.stderr)
    return 128 + flag.signal


def _simulate(args, flag, tees) -> int:
    from orchestrator.cosim import assembly as asm

    try:
        checked, plan = _prepare_simulation(args)
    except (ValueError, OSError, asm.AssemblyError) as e:
        return usage_error(str(e))
    out = Path(args.out) if args.out else new_out_dir(RESULTS, "simulate")
    problem = _check_out(out)
    if problem:
        return usage_error(problem)
    from orchestrator.cosim.files import OutputBusy, OutputLock

    try:  # one writer per output folder (docs/cosim.md, Output files)
        lock = OutputLock(out, "simulate").acquire()
    except OutputBusy as e:
        return usage_error(str(e))
    try:
        return _simulate_into(args, flag, tees, checked, plan, out)
    finally:
        lock.release()


def _simulate_into(args, flag, tees, checked, plan, out: Path) -> int:
    """The part of ``simulate`` that writes into ``out`` (it holds the folder's lock)."""
    from orchestrator import signals
    from orchestrator.cosim import assembly as asm
    from orchestrator.cosim import master
    from orchestrator.study import report

    try:
        master.check_record_fits(checked, out, keep=False)
    except asm.AssemblyError as e:
        return usage_error(str(e))
    if flag.signal:
        return _interrupted(flag, checked.t_start)
    for name in _FIGURES:  # an earlier run's figures must not stay beside this one
        (out / name).unlink(missing_ok=True)
    for group, reason in plan.left_out:
        print(f"quadfmu: note: metric {group} left out: {reason}", file=sys.stderr)
    t0 = time.perf_counter()
    rec, every, rows, outcome, failed = _run_simulation(checked, out, flag, tees)
    wall = time.perf_counter() - t0
    info = _run_info(args, checked, wall, outcome, failed)
    info["n_rows_written"] = rows
    if every > 1:
        info["report_every_nth_row"] = every
    interrupted = outcome is not None and outcome.interrupted
    if interrupted:
        name = signals.signal_name(outcome.interrupted)
        info["interrupted"] = f"{name} at t = {outcome.ended_at!r} s"
    report.simulate_report(rec, out, info, plan=plan)
    print(f"wrote {out}/result.csv, metrics.json, report.md ({rows} rows, {wall:.1f} s)")
    if info.get("warnings"):
        print(f"quadfmu: {info['warnings']} fmi2Warning(s) during the run (see report.md)",
              file=sys.stderr)
    if interrupted:
        return _interrupted(flag, outcome.ended_at)
    if info.get("ended_by"):
        print(f"quadfmu: notice: component {outcome.ended_by!r} ended the simulation at "
              f"t = {outcome.ended_at!r} s; the record stops there", file=sys.stderr)
    if failed:
        print(f"quadfmu: simulation failed: {failed}", file=sys.stderr)
        return 1
    if flag.signal:  # after the last step: the run itself is complete
        return _interrupted(flag, checked.t_end)
    m = json.loads((out / "metrics.json").read_text())
    if "rms_ex" in m:
        print(f"RMS e_x {m['rms_ex']:.5f}  e_y {m['rms_ey']:.5f}  e_z {m['rms_ez']:.5f} m")
    return 0


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quadfmu",
        description="FMI co-simulation of An, Zhou & Wang (2024): build, simulate, reproduce.",
    )
    sub = p.add_subparsers(dest="verb", required=True)

    b = sub.add_parser("build", help="build every FMU into fmus/ (or --out)")
    b.add_argument("--out", default=None,
                   help="output folder (default: fmus/ of the checkout; an installed copy "
                        "needs --out)")
    b.add_argument("--only", nargs="*", help="build only these FMUs (by name)")
    b.add_argument("--loader", action="store_true",
                   help="first recompile the C loader every FMU's binary starts with "
                        "(needs a C compiler; docs/hosts.md), then build")
    b.set_defaults(func=cmd_build)

    i = sub.add_parser("info", help="ports, units, parameters and defaults of an FMU")
    i.add_argument("fmu", help="path to an .fmu, or a packaged FMU's name (quadfmu fmus)")
    i.set_defaults(func=cmd_info)

    s = sub.add_parser("simulate", help="run an assembly; write result.csv, metrics.json, report")
    s.add_argument("--assembly", default=str(DEFAULT_ASSEMBLY),
                   help="assembly: a TOML or .ssp file, or a packaged one's name (paper, "
                        "open_loop; `quadfmu fmus` lists them); default: paper")
    add_run_arguments(s, set_help="override a parameter (repeatable)")
    s.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    s.set_defaults(func=cmd_simulate)

    import importlib
    import importlib.util

    for verb in VERBS:
        mod = f"{__package__}.study.{verb}"
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).register(sub)
    from orchestrator.study.sweep.verb import register as register_sweep

    register_sweep(sub)
    return p


def main(argv=None) -> int:
    args = make_parser().parse_args(argv)
    if args.func is cmd_simulate:  # its own handling: it keeps the part flown
        return args.func(args)
    return _run_verb(args)


def _run_verb(args) -> int:
    """Run a verb; the first SIGINT or SIGTERM stops it (docs/cosim.md, Interruptions).

    No FMU is blamed: a flight in this process stops at its next step boundary, a wait
    on Dask workers ends at once; the executor then cancels what is pending and shuts
    its cluster down (the workers remove their extracted FMUs). What a verb keeps of the
    work done is its own (``sweep`` keeps every finished run); the exit status is 130
    (SIGINT) or 143 (SIGTERM).
    """
    from orchestrator import signals
    from orchestrator.cosim import master

    def second(signum):
        from orchestrator.study.executor import remove_scratch
        from orchestrator.study.verbs import pass_on

        pass_on(signum)  # a step of reproduce ends at once too
        remove_scratch()
        print(f"quadfmu: {signals.signal_name(signum)} again: stopped at once",
              file=sys.stderr)

    with signals.interrupt_on_signals(on_second=second) as flag:
        try:
            code = args.func(args)
        except master.Interrupted as e:
            print(f"quadfmu: {args.verb}: {e}; stopped", file=sys.stderr)
            return 128 + e.signal
        except OSError as e:
            return _write_failure(args.verb, e)
        if flag.signal and code == 0:  # after the last flight: the work is complete
            print(f"quadfmu: {args.verb}: interrupted "
                  f"({signals.signal_name(flag.signal)}) as it finished",
                  file=sys.stderr)
            return 128 + flag.signal
        return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

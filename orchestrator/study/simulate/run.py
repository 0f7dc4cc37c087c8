"""``run(options, stop)``: one ``quadfmu simulate`` run into its output folder.

The record streams to result.csv as it fills; every n-th row is teed for the report
(:class:`Tee`, within :data:`REPORT_BUDGET`); metrics.json, the figures and report.md
follow (:func:`orchestrator.study.report.simulate_report`). Messages and exit codes are the
verb's (docs/cosim.md, Interruptions; Output files).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from orchestrator.study.simulate.options import SimulateOptions
from orchestrator.study.verbs import RESULTS, apply_swaps, new_out_dir, usage_error

#: Bytes of record that ``simulate`` holds for its metrics and figures: the paper's 100 s
#: run (about 46 MB) is held whole, so its metrics are exact; a longer run's report is
#: computed on every n-th row (said in report.md and metrics.json); result.csv holds every
#: row.
REPORT_BUDGET = 64 * 2**20

#: the figures a run writes (an earlier run's are removed first)
FIGURES = ("signals.png", "path3d.png", "position_errors.png", "euler_angles.png",
           "attitude_errors.png", "actuation.png")


class Tee:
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


def check_out(out: Path) -> str | None:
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


def prepare(options: SimulateOptions):
    """Load, swap, override (``--set``) and check the assembly; decide the metrics (before
    the run). Returns ``(checked, metrics plan)``."""
    from orchestrator.cosim import master
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.study import report

    request = options.request
    a = load_assembly(options.assembly, check=False)
    a = apply_swaps(a, options.position, options.attitude)
    if request.params:  # refusals name the flag (origin), not an "override"
        a = a.with_parameters(request.params, origin="--set")
    checked = master.prepare(a, replace(request, params=None))
    return checked, report.metrics_plan(checked)


def interrupted(signum: int, at) -> int:
    """Say where a signal stopped the run; the exit status 128 + signal."""
    from orchestrator.cosim import master

    print(f"quadfmu: interrupted ({master.signal_name(signum)}) at t = {at!r} s",
          file=sys.stderr)
    return 128 + signum


def run(options: SimulateOptions, stop=None, streams: list | None = None) -> int:
    """Run ``quadfmu simulate``; returns its exit status (2: a usage error, before anything
    is written; 1: the run failed; 128 + signal: ``stop`` stopped it).

    ``stop`` (a :class:`~orchestrator.cosim.master.StopFlag`) is read once per step;
    ``streams`` receives the CSV stream the run opens (to be closed on a second signal).
    """
    from orchestrator.cosim import master
    from orchestrator.cosim.system.errors import AssemblyError

    stop = stop if stop is not None else master.StopFlag()
    if options.request is None:
        options = replace(options, request=master.RunOptions())
    try:
        checked, plan = prepare(options)
    except (ValueError, OSError, AssemblyError) as e:
        return usage_error(str(e))
    out = Path(options.out) if options.out else new_out_dir(RESULTS, "simulate")
    problem = check_out(out)
    if problem:
        return usage_error(problem)
    from orchestrator.cosim.files import OutputBusy, OutputLock

    try:  # one writer per output folder (docs/cosim.md, Output files)
        lock = OutputLock(out, "simulate").acquire()
    except OutputBusy as e:
        return usage_error(str(e))
    try:
        return _into(options, stop, streams if streams is not None else [], checked, plan,
                     out)
    finally:
        lock.release()


def _stream(checked, out: Path, stop, streams: list):
    """Run, streaming result.csv; returns (record for the report, every, rows written,
    outcome or None, SimulationError or None)."""
    from orchestrator.cosim import master, record

    every = max(1, -(-master.record_bytes(checked) // REPORT_BUDGET))
    dtype = master.record_dtype(checked)
    stream = record.CSVStream(out / "result.csv", dtype.names)
    streams.append(stream)
    tee = Tee(stream, every, dtype, checked.n_steps + 1)
    try:
        outcome = master.execute(checked, progress=True, stop=stop, sink=tee, keep=False)
        failed = None
    except master.SimulationError as e:
        outcome, failed = None, e
    finally:
        stream.close()
    return tee.record(), every, stream.rows, outcome, failed


def run_info(options: SimulateOptions, checked, wall, outcome, failed) -> dict:
    """What report.md and metrics.json say about the run."""
    info = {"assembly": str(options.assembly), "wall_time_s": wall,
            "ordering": options.request.ordering,
            "failed": str(failed) if failed else None,
            # the file each component flew (docs/cosim.md, FMU look-up)
            "fmus": {c: str(checked.infos[c].path) for c in checked.assembly.component_names}}
    if outcome is not None and outcome.warnings:
        info["warnings"] = len(outcome.warnings)
        info["warning_messages"] = [str(w) for w in outcome.warnings]
    if outcome is not None and outcome.ended_by:
        info["ended_by"], info["ended_at"] = outcome.ended_by, outcome.ended_at
    return info


def _into(options: SimulateOptions, stop, streams: list, checked, plan, out: Path) -> int:
    """The part of the run that writes into ``out`` (it holds the folder's lock)."""
    from orchestrator.cosim import master
    from orchestrator.cosim.system.errors import AssemblyError
    from orchestrator.study import report

    try:
        master.check_record_fits(checked, out, keep=False)
    except AssemblyError as e:
        return usage_error(str(e))
    if stop.signal:
        return interrupted(stop.signal, checked.t_start)
    for name in FIGURES:  # an earlier run's figures must not stay beside this one
        (out / name).unlink(missing_ok=True)
    for group, reason in plan.left_out:
        print(f"quadfmu: note: metric {group} left out: {reason}", file=sys.stderr)
    t0 = time.perf_counter()
    rec, every, rows, outcome, failed = _stream(checked, out, stop, streams)
    wall = time.perf_counter() - t0
    info = run_info(options, checked, wall, outcome, failed)
    info["n_rows_written"] = rows
    if every > 1:
        info["report_every_nth_row"] = every
    stopped = outcome is not None and outcome.interrupted
    if stopped:
        name = master.signal_name(outcome.interrupted)
        info["interrupted"] = f"{name} at t = {outcome.ended_at!r} s"
    report.simulate_report(rec, out, info, plan=plan)
    print(f"wrote {out}/result.csv, metrics.json, report.md ({rows} rows, {wall:.1f} s)")
    if info.get("warnings"):
        print(f"quadfmu: {info['warnings']} fmi2Warning(s) during the run (see report.md)",
              file=sys.stderr)
    if stopped:
        return interrupted(stop.signal, outcome.ended_at)
    if info.get("ended_by"):
        print(f"quadfmu: notice: component {outcome.ended_by!r} ended the simulation at "
              f"t = {outcome.ended_at!r} s; the record stops there", file=sys.stderr)
    if failed:
        print(f"quadfmu: simulation failed: {failed}", file=sys.stderr)
        return 1
    if stop.signal:  # after the last step: the run itself is complete
        return interrupted(stop.signal, checked.t_end)
    m = json.loads((out / "metrics.json").read_text())
    if "rms_ex" in m:
        print(f"RMS e_x {m['rms_ex']:.5f}  e_y {m['rms_ey']:.5f}  e_z {m['rms_ez']:.5f} m")
    return 0

"""Resources of many FMU life cycles: memory and sys.path in one process, exits of many.

    python bench/bench_cycles.py [--fmu-dir fmus] [--fmu QuadrotorPlant] [--cycles 500]
                                 [--steps 100] [--exits 100] [--tracemalloc] [--finalize]

**Cycles.** One process instantiates, simulates ``--steps`` steps of 1 ms and frees the
FMU ``--cycles`` times (fmpy, raw FMI calls, one extraction), and reports the resident
memory growth per cycle (after 20 warm-up cycles) and the length of ``sys.path`` (pythonfmu
puts the FMU's resources folder on it at every fmi2Instantiate). With ``--tracemalloc``
it also lists where the Python allocations that survive the cycles were made, by file.

**Exits.** ``--exits`` processes each run one short simulation and exit, in three ways:
``clean`` (terminate and free), ``misuse`` (a set of an unknown value reference and of an
output first: Error logged, doStep Discard, then terminate and free) and ``abandon`` (the
same misuse, then exit with the instance still allocated). None of them calls pythonfmu's
``finalizePythonInterpreter`` first (docs/tools.md#exit-time-abort), so an exit-time abort
would show (``--finalize``: they do, as our master and test driver do); every exit code
other than 0 is counted as abnormal.

The driver never imports a quadfmu package: the FMUs run their bundled code. Compare two
builds by running it once per ``--fmu-dir``.
"""

from __future__ import annotations

import argparse
import gc
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

H = 1e-3


def rss_kb() -> int:
    """Resident set size of this process in KiB (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


def one_cycle(md, unzip, steps: int, misuse: str = "", free_it: bool = True) -> None:
    """Instantiate, (misuse,) initialise, step, terminate and free one instance."""
    vars_ = {v.name: v for v in md.modelVariables}
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    u = [float(vars_[n].start or 0.0) for n in (v.name for v in md.modelVariables
                                                  if v.causality == "input")]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate(loggingOn=False)
    fmu.setupExperiment(startTime=0.0)
    if misuse:
        fmu.setReal([99999, outs[0]], [1.0, 2.0])  # OK now (Error logged); was fmi2Fatal
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for k in range(steps):
        if ins:
            fmu.setReal(ins, u)
        try:
            fmu.doStep(k * H, H)
        except Exception:  # Discard after the misuse: the run ends here
            break
        fmu.getReal(outs)
    if free_it:
        fmu.terminate()
        fmu.freeInstance()


def cycles(fmu_path: Path, n: int, steps: int, trace: bool) -> None:
    md = read_model_description(str(fmu_path))
    unzip = extract(str(fmu_path))
    path0 = len(sys.path)
    warm = min(20, n // 5)
    for _ in range(warm):
        one_cycle(md, unzip, steps)
    if trace:
        import tracemalloc

        tracemalloc.start(1)
        gc.collect()
        snap0 = tracemalloc.take_snapshot()
    r0, t0 = rss_kb(), time.perf_counter()
    for _ in range(n - warm):
        one_cycle(md, unzip, steps)
    r1, dt = rss_kb(), time.perf_counter() - t0
    print(f"{fmu_path.name}: {n} instantiate-simulate({steps} steps)-free cycles in one process")
    print(f"  RSS {r0} -> {r1} KiB over the last {n - warm} cycles: "
          f"{(r1 - r0) / (n - warm):.1f} KiB per cycle; {dt / (n - warm) * 1e3:.1f} ms per cycle")
    print(f"  sys.path: {path0} entries before the first cycle, {len(sys.path)} after")
    if trace:
        gc.collect()  # what survives a collection is held, not garbage
        snap1 = tracemalloc.take_snapshot()
        stats = snap1.compare_to(snap0, "filename")
        print("  Python allocations that survived the cycles, by file (top 6):")
        for s in stats[:6]:
            print(f"    {s.size_diff / 1024:9.1f} KiB in {s.count_diff:6d} blocks  "
                  f"{s.traceback[0].filename}")
        tracemalloc.stop()


def child(fmu_path: str, mode: str) -> int:
    """One short simulation, then exit (the ``--child`` entry point).

    ``mode`` is ``clean``, ``misuse`` or ``abandon``; with a ``+finalize`` suffix the
    process calls pythonfmu's ``finalizePythonInterpreter`` from an atexit handler, as
    ``orchestrator.cosim.description.pythonfmu`` and the test driver do.
    """
    mode, _, extra = mode.partition("+")
    md = read_model_description(fmu_path)
    unzip = extract(fmu_path)
    if extra == "finalize":
        import atexit
        import ctypes

        lib = next((Path(unzip) / "binaries").rglob("*.so"))

        def release():
            fn = ctypes.CDLL(str(lib), mode=os.RTLD_NOLOAD | os.RTLD_NOW).finalizePythonInterpreter
            fn.argtypes, fn.restype = [], None
            fn()

        atexit.register(release)
    one_cycle(md, unzip, 20, misuse=mode != "clean", free_it=mode != "abandon")
    return 0


def exits(fmu_path: Path, n: int, finalize: bool) -> None:
    print(f"{fmu_path.name}: {n} processes per mode, each one short simulation then exit"
          + (" (finalizePythonInterpreter at exit)" if finalize else ""))
    for mode in ("clean", "misuse", "abandon"):
        mode += "+finalize" if finalize else ""
        codes: Counter = Counter()
        for _ in range(n):
            p = subprocess.run([sys.executable, __file__, "--child", mode, str(fmu_path)],
                               capture_output=True, text=True)
            codes[p.returncode] += 1
        abnormal = n - codes[0]
        print(f"  {mode:8s}: {abnormal} abnormal exits of {n}  (exit codes {dict(codes)})")


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        return child(sys.argv[3], sys.argv[2])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", type=Path, default=Path(__file__).parents[1] / "fmus")
    ap.add_argument("--fmu", default="QuadrotorPlant")
    ap.add_argument("--cycles", type=int, default=500)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--exits", type=int, default=100)
    ap.add_argument("--tracemalloc", action="store_true")
    ap.add_argument("--finalize", action="store_true",
                    help="the exiting processes call finalizePythonInterpreter first")
    args = ap.parse_args()
    path = args.fmu_dir / f"{args.fmu}.fmu"
    if args.cycles:
        cycles(path, args.cycles, args.steps, args.tracemalloc)
    if args.exits:
        exits(path, args.exits, args.finalize)
    return 0


if __name__ == "__main__":
    sys.exit(main())

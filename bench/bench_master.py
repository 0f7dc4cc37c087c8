"""Benchmark the master's hot loop against the raw FMI calls, in one tree or two side by side.

The master's three test FMUs (``tests/cosim/fmu_src``) fly the same 3-FMU Gauss-Seidel
assembly (source -> gain -> latch, the latch fed back into the gain, every Real output
recorded), written as a TOML file, for ``--steps`` steps with:

* ``master``: ``orchestrator.cosim.master.run(path, t_end=...)`` (``from orchestrator
  import master``, the API every checkout has);
* ``naive``: a loop on fmpy's ``FMU2Slave.setReal``/``doStep``/``getReal`` wrappers, a
  dict of values and a list of rows (one tree only);
* ``floor``: the raw FMI calls alone on preallocated ctypes arrays (1 set, 1 step, 1 get
  per FMU per step; no exchange, no record): what the FMUs themselves cost, so
  ``master - floor`` is the master's own cost per step above the raw FMI calls.

Usage::

    python bench/bench_master.py [--steps 20000] [--repeat 5] [--pairs 3]
    python bench/bench_master.py OLD_CHECKOUT [NEW_CHECKOUT] [--steps 20000] [--repeat 5]

Without a checkout it measures this tree (master, naive, floor). With ``OLD`` (and
``NEW``, by default the checkout this script lives in) it measures master and floor in
both and prints, per tree, the master, the floor and the master's overhead (master -
floor) per FMU-step, and the ratios new/old of the overheads and of the master.

How it measures:

* Every measurement runs in a fresh process started with the tree's own ``orchestrator``
  and ``src`` first on ``PYTHONPATH`` (``TREE:TREE/src``), as ``bench/bench_trees.py``
  does; the process refuses to measure when ``orchestrator`` is imported from elsewhere
  (the editable install of another checkout). The code that runs there is this file's,
  the same for both trees; it uses only ``master.run`` on a TOML path and fmpy, so it
  does not depend on where a checkout keeps its modules.
* Each variant is timed from instantiation to ``freeInstance`` for ``--steps`` steps and
  for 1 step; the per-step cost is the difference divided by ``steps - 1``, so loading,
  checking, instantiation and initialisation cancel while everything the master does per
  step (the exchange, the record rows, their post-processing) is counted.
* A process warms up (imports, extraction, page cache; 200 steps of each variant), then
  takes ``--pairs`` samples of each variant, alternating their order; the processes of
  the two trees alternate ``--repeat`` times, so drift of the machine hits both alike.
  Figures are the medians of the ``repeat * pairs`` samples of a tree; the overhead is
  the median of the per-sample differences master - floor (the two taken back to back).
* Times are process CPU time (``time.process_time``) by default: the loop is
  single-threaded and CPU-bound, and on a shared machine CPU time does not count the time
  the process waited for a core; ``--clock wall`` uses ``time.perf_counter``.

The FMUs are built once, by the NEW tree's ``tests/cosim/fmu_src/qf_test_build.py`` (the
output names it), and both trees fly the same files. The build is pythonfmu's packing of
those three scripts plus a rewrite of their ``modelDescription.xml``; it holds none of the
master's code, so one set of files keeps the FMUs out of the comparison: a difference is
the master's. The overhead is a small difference of two large figures (about 0.5 of
6 us per FMU-step here): its ratio is noisy on a busy machine. To judge the noise, look at
the floors (the same FMUs, the same code: their ratio should be 1) and the overhead's
quartiles, or compare a tree with itself (``bench_master.py OLD OLD``: any ratio away
from 1 is noise); raise ``--repeat`` and ``--pairs`` and measure on a quiet machine before
reading a ratio within a few per cent.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
ORDER = ("gain", "latch", "source")
FILES = {"source": "QfTestSource.fmu", "gain": "QfTestGain.fmu", "latch": "QfTestLatch.fmu"}
PARAMS = {"gain": {"k": 0.5}}
LINKS = (("source", "y", "gain", "u"), ("gain", "y", "latch", "a"), ("latch", "xa", "gain", "v"))
WARM_STEPS = 200
CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}
BUILDER = Path("tests") / "cosim" / "fmu_src" / "qf_test_build.py"


# ---------------------------------------------------------------- the parent process

def real_outputs(fmu: Path) -> list[str]:
    """The Real outputs of an FMU, in model-description order."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


def write_assembly(folder: Path, steps: int) -> Path:
    """Write the benchmark assembly as ``folder/bench_master.toml`` (the FMUs in ``folder``)."""
    record = [f"{name}.{out}" for name in ("source", "gain", "latch")
              for out in real_outputs(folder / FILES[name])]
    lines = ['name = "bench_master"', 'fmu_dir = "."', "", "[experiment]", "t_start = 0.0",
             f"t_end = {steps * H!r}", f"step = {H!r}", 'ordering = "gauss-seidel"',
             "order = [" + ", ".join(f'"{n}"' for n in ORDER) + "]", ""]
    for name in ("source", "gain", "latch"):
        lines += [f"[components.{name}]", f'fmu = "{FILES[name]}"', ""]
        if name in PARAMS:
            lines += [f"[components.{name}.parameters]"]
            lines += [f"{var} = {value!r}" for var, value in PARAMS[name].items()] + [""]
    for src, out, dst, inp in LINKS:
        lines += ["[[connections]]", f'from = "{src}"', f'to = "{dst}"',
                  f'signals = ["{out}->{inp}"]', ""]
    lines += ["[record]", "signals = [" + ", ".join(f'"{r}"' for r in record) + "]", ""]
    path = folder / "bench_master.toml"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def build_fmus(builder_tree: Path, folder: Path) -> None:
    """Build the three test FMUs into ``folder`` with ``builder_tree``'s builder."""
    sys.path.insert(0, str(builder_tree / BUILDER.parent))
    try:
        import qf_test_build
    finally:
        sys.path.pop(0)
    built = qf_test_build.build_test_fmus(folder)
    for name, file in FILES.items():
        if built[name] != folder / file:
            raise SystemExit(f"{builder_tree / BUILDER}: built {built[name]}, expected "
                             f"{folder / file}")


def measure(tree: Path, toml: Path, args: argparse.Namespace, variants: tuple[str, ...]
            ) -> dict[str, list[float]]:
    """One fresh process on ``tree``: its samples, seconds per step, for each variant."""
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{tree / 'src'}")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(tree), str(toml),
           "--steps", str(args.steps), "--pairs", str(args.pairs), "--clock", args.clock,
           "--variants", ",".join(variants)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=toml.parent,
                          timeout=1800)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: the measuring process failed (exit {proc.returncode}):\n"
                         f"{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def check_tree(label: str, tree: Path) -> Path:
    """A checkout: it must hold ``orchestrator/cosim/master.py`` (exit 2 otherwise)."""
    tree = tree.resolve()
    if not (tree / "orchestrator" / "cosim" / "master.py").is_file():
        print(f"bench_master: {label} {tree} is not a quadfmu checkout "
              "(no orchestrator/cosim/master.py)", file=sys.stderr)
        raise SystemExit(2)
    return tree


def per_fmu_step_us(seconds_per_step: float) -> float:
    return seconds_per_step / len(ORDER) * 1e6


def report_one(tree: Path, samples: dict[str, list[float]], args: argparse.Namespace) -> None:
    """Today's single-tree output: master, naive, floor, naive/master, the overheads."""
    med = {name: statistics.median(ts) for name, ts in samples.items()}
    n = len(samples["master"])
    print(f"{len(ORDER)} FMUs, {args.steps} steps, {n} samples ({args.repeat} processes x "
          f"{args.pairs}), medians, {args.clock} time, tree {tree}")
    for name, value in med.items():
        spread = ", ".join(f"{t * args.steps:.3f}" for t in samples[name])
        print(f"  {name:<7} {value * args.steps:8.3f} s   {per_fmu_step_us(value):6.2f} us per "
              f"FMU-step   [{spread}]")
    print(f"  naive / master = {med['naive'] / med['master']:.2f}")
    over = statistics.median(m - f for m, f in zip(samples["master"], samples["floor"],
                                                   strict=True))
    naive_over = statistics.median(m - f for m, f in zip(samples["naive"], samples["floor"],
                                                         strict=True))
    print(f"  master overhead over the raw FMI calls: {per_fmu_step_us(over):.2f} us per "
          f"FMU-step (naive: {per_fmu_step_us(naive_over):.2f} us)")


def summary(samples: dict[str, list[float]]) -> tuple[float, float, float, float, float]:
    """(master, floor, overhead) medians and the overhead's quartiles, seconds per step."""
    over = [m - f for m, f in zip(samples["master"], samples["floor"], strict=True)]
    if len(over) > 1:
        q1, _, q3 = statistics.quantiles(over, n=4, method="inclusive")
    else:
        q1 = q3 = over[0]
    return (statistics.median(samples["master"]), statistics.median(samples["floor"]),
            statistics.median(over), q1, q3)


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, build the FMUs once, measure, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, nargs="?", help="the previous checkout (compare)")
    parser.add_argument("new", type=Path, nargs="?", default=ROOT,
                        help="the new checkout (default: the one this script lives in)")
    parser.add_argument("--steps", type=int, default=20000, help="steps per run (>= 2)")
    parser.add_argument("--repeat", type=int, default=5,
                        help="measuring processes per tree (>= 1)")
    parser.add_argument("--pairs", type=int, default=3, help="samples per process (>= 1)")
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="cpu")
    parser.add_argument("--worker", nargs=2, metavar=("TREE", "TOML"), help=argparse.SUPPRESS)
    parser.add_argument("--variants", default="master,floor", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    for flag, value, low in (("--steps", args.steps, 2), ("--repeat", args.repeat, 1),
                             ("--pairs", args.pairs, 1)):
        if value < low:
            parser.error(f"{flag} {value}: must be at least {low}")
    if args.worker:
        worker(Path(args.worker[0]), Path(args.worker[1]), args.steps, args.pairs,
               CLOCKS[args.clock], tuple(args.variants.split(",")))
        return
    new = check_tree("NEW", args.new)
    old = None if args.old is None else check_tree("OLD", args.old)
    if not (new / BUILDER).is_file():
        parser.error(f"NEW {new}: no {BUILDER} to build the test FMUs with")
    with tempfile.TemporaryDirectory(prefix="quadfmu_bench_") as tmp:
        folder = Path(tmp)
        build_fmus(new, folder)
        toml = write_assembly(folder, args.steps)
        if old is None:
            samples: dict[str, list[float]] = {"master": [], "naive": [], "floor": []}
            for _ in range(args.repeat):
                for name, ts in measure(new, toml, args, tuple(samples)).items():
                    samples[name] += ts
            report_one(new, samples, args)
            return
        trees = {"old": old, "new": new}
        pooled = {label: {"master": [], "floor": []} for label in trees}
        for _ in range(args.repeat):
            for label, tree in trees.items():
                for name, ts in measure(tree, toml, args, ("master", "floor")).items():
                    pooled[label][name] += ts
    n = args.repeat * args.pairs
    print(f"{len(ORDER)} FMUs (source -> gain -> latch, latch fed back), {args.steps} steps, "
          f"medians of {n} samples ({args.repeat} alternating processes per tree x "
          f"{args.pairs}), {args.clock} time, us per FMU-step")
    print(f"  FMUs built once by {new / BUILDER}; both trees fly the same files")
    figures = {}
    for label, tree in trees.items():
        master, floor, over, q1, q3 = figures[label] = summary(pooled[label])
        print(f"  {label} {tree}: master {per_fmu_step_us(master):6.3f}  floor "
              f"{per_fmu_step_us(floor):6.3f}  overhead (master - floor) "
              f"{per_fmu_step_us(over):6.3f}  (quartiles {per_fmu_step_us(q1):.3f}, "
              f"{per_fmu_step_us(q3):.3f})")
    (mo, fo, oo, *_), (mn, fn, on, *_) = figures["old"], figures["new"]
    print(f"  new/old: overhead {on / oo:.3f}, master {mn / mo:.3f} (floor {fn / fo:.3f})")


# ---------------------------------------------------------------- the measuring process

class Slaves:
    """The three FMUs through fmpy's FMU2Slave (extracted once per process)."""

    def __init__(self, folder: Path):
        from fmpy import extract, read_model_description

        self.tmp = tempfile.mkdtemp(prefix="quadfmu_bench_floor_")
        self.mds, self.dirs = {}, {}
        for name in ORDER:
            path = str(folder / FILES[name])
            self.mds[name] = read_model_description(path, validate=False)
            self.dirs[name] = extract(path, unzipdir=os.path.join(self.tmp, name))

    def close(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def vr(self, name: str, var: str) -> int:
        return next(v.valueReference for v in self.mds[name].modelVariables if v.name == var)

    def outputs(self, name: str) -> list[str]:
        return [v.name for v in self.mds[name].modelVariables if v.causality == "output"
                and v.type == "Real"]

    def open(self, steps: int) -> dict:
        """Instantiated and initialised slaves, {name: FMU2Slave}."""
        from fmpy.fmi2 import FMU2Slave

        slaves = {}
        for name in ORDER:
            md = self.mds[name]
            slave = FMU2Slave(guid=md.guid, unzipDirectory=self.dirs[name],
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=name)
            slave.instantiate()
            slave.setupExperiment(startTime=0.0, stopTime=steps * H)
            for var, value in PARAMS.get(name, {}).items():
                slave.setReal([self.vr(name, var)], [value])
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            slaves[name] = slave
        return slaves


def close_all(slaves: dict) -> None:
    for slave in slaves.values():
        slave.terminate()
        slave.freeInstance()


def run_naive(fmus: Slaves, steps: int) -> None:
    """The run with fmpy's per-call wrappers, a dict of values and a list of rows."""
    slaves = fmus.open(steps)
    inputs = {n: [(fmus.vr(n, i), (s, o)) for s, o, t, i in LINKS if t == n] for n in ORDER}
    outputs = {n: fmus.outputs(n) for n in ORDER}
    out_vrs = {n: [fmus.vr(n, o) for o in outputs[n]] for n in ORDER}
    values: dict[tuple[str, str], float] = {}
    rows = []
    try:
        for name, slave in slaves.items():
            values.update(zip(((name, o) for o in outputs[name]),
                              slave.getReal(out_vrs[name]), strict=True))
        for k in range(steps):
            t = k * H
            rows.append([t] + [values[(n, o)] for n in ORDER for o in outputs[n]])
            for name in ORDER:
                slave = slaves[name]
                if inputs[name]:
                    slave.setReal([vr for vr, _ in inputs[name]],
                                  [values[src] for _, src in inputs[name]])
                slave.doStep(t, H)
                values.update(zip(((name, o) for o in outputs[name]),
                                  slave.getReal(out_vrs[name]), strict=True))
        rows.append([steps * H] + [values[(n, o)] for n in ORDER for o in outputs[n]])
    finally:
        close_all(slaves)


def run_floor(fmus: Slaves, steps: int) -> None:
    """The raw FMI calls alone (1 set, 1 step, 1 get per FMU per step)."""
    slaves = fmus.open(steps)
    calls = []
    try:
        for name, slave in slaves.items():
            ins = [fmus.vr(name, i) for s, o, t, i in LINKS if t == name]
            outs = [fmus.vr(name, o) for o in fmus.outputs(name)]
            in_vr = (ctypes.c_uint * max(len(ins), 1))(*ins)
            out_vr = (ctypes.c_uint * len(outs))(*outs)
            calls.append((
                slave.component, slave.dll.fmi2SetReal, len(ins), in_vr,
                (ctypes.c_double * max(len(ins), 1))(), slave.dll.fmi2DoStep,
                slave.dll.fmi2GetReal, len(outs), out_vr, (ctypes.c_double * len(outs))(),
            ))
        for k in range(steps):
            t = k * H
            for comp, set_real, n_in, in_vr, in_arr, do_step, get_real, n_out, out_vr, out in calls:
                if n_in:
                    set_real(comp, in_vr, n_in, in_arr)
                do_step(comp, t, H, 1)
                get_real(comp, out_vr, n_out, out)
    finally:
        close_all(slaves)


def worker(tree: Path, toml: Path, steps: int, pairs: int, clock, variants: tuple[str, ...]
           ) -> None:
    """Measure in this process (``tree`` first on PYTHONPATH); print the samples as JSON."""
    import orchestrator
    from orchestrator import master

    where = Path(orchestrator.__file__).resolve()
    if not where.is_relative_to(tree.resolve()):
        raise SystemExit(f"orchestrator imported from {where}, not from the tree {tree}")
    fmus = Slaves(toml.parent)
    runs = {"master": lambda n: master.run(toml, t_end=n * H),
            "naive": lambda n: run_naive(fmus, n),
            "floor": lambda n: run_floor(fmus, n)}

    def per_step(name: str) -> float:
        start = clock()
        runs[name](1)
        one = clock() - start
        start = clock()
        runs[name](steps)
        return (clock() - start - one) / (steps - 1)

    try:
        for name in variants:  # warm up: imports, extraction, page cache
            runs[name](WARM_STEPS)
        samples: dict[str, list[float]] = {name: [] for name in variants}
        for i in range(pairs):
            for name in variants if i % 2 == 0 else variants[::-1]:
                samples[name].append(per_step(name))
    finally:
        fmus.close()
    print(json.dumps(samples))


if __name__ == "__main__":
    main()

"""Benchmark the master's hot loop against a naive loop on fmpy's wrappers.

Builds the master's three test FMUs (``tests/cosim/fmu_src``) into a temporary
folder and runs the same 3-FMU Gauss-Seidel assembly (source -> gain -> latch, with the
latch fed back into the gain; every output recorded) for ``--steps`` steps with:

* ``master``: :func:`orchestrator.cosim.master.run` (preallocated ctypes arrays, raw
  ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal``, preindexed numpy gathers);
* ``naive``: a loop on fmpy's ``FMU2Slave.setReal``/``doStep``/``getReal`` wrappers, a
  dict of values and a list of rows;
* ``floor``: the raw FMI calls alone on preallocated arrays (no exchange, no record):
  what the FMUs themselves cost, so ``master - floor`` is the master's own overhead.

The variants are interleaved over ``--repeat`` repetitions; medians are printed.

Usage::

    python bench/bench_master.py [--steps 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "cosim" / "fmu_src"))

import qf_test_build  # noqa: E402
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from orchestrator.cosim.assembly import (  # noqa: E402
    Assembly,
    Component,
    Connection,
    Experiment,
    check_assembly,
)
from orchestrator.cosim.fmu import fmu_info  # noqa: E402
from orchestrator.cosim.master import simulate  # noqa: E402

H = 1e-3
ORDER = ("gain", "latch", "source")
LINKS = (("source", "y", "gain", "u"), ("gain", "y", "latch", "a"), ("latch", "xa", "gain", "v"))


def make_assembly(fmus: dict[str, Path], steps: int) -> Assembly:
    """The benchmark assembly (every Real output recorded, as the naive loop does)."""
    record = tuple(
        f"{name}.{var.name}" for name in ("source", "gain", "latch")
        for var in fmu_info(fmus[name]).variables.values()
        if var.causality == "output" and var.type == "Real"
    )
    return Assembly(
        name="bench",
        experiment=Experiment(step=H, t_end=steps * H, ordering="gauss-seidel", order=ORDER),
        components=(
            Component("source", fmus["source"].name),
            Component("gain", fmus["gain"].name, parameters={"k": 0.5}),
            Component("latch", fmus["latch"].name),
        ),
        connections=tuple(Connection(s, t, ((o, i),)) for s, o, t, i in LINKS),
        record=record,
        fmu_dir=fmus["source"].parent,
    )


def run_master(fmus: dict[str, Path], steps: int) -> float:
    """Seconds for one run of the master (checking excluded, instantiation included)."""
    checked = check_assembly(make_assembly(fmus, steps))
    start = time.perf_counter()
    simulate(checked)
    return time.perf_counter() - start


class _Naive:
    """Instances made with fmpy's FMU2Slave, used through its wrappers."""

    def __init__(self, fmus: dict[str, Path], params: dict[str, dict[str, float]]):
        self.slaves, self.mds = {}, {}
        for name in ORDER:
            path = str(fmus[name])
            md = read_model_description(path, validate=False)
            slave = FMU2Slave(
                guid=md.guid, unzipDirectory=extract(path),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name,
            )
            self.slaves[name], self.mds[name] = slave, md
        self.params = params

    def vr(self, name: str, var: str) -> int:
        return next(v.valueReference for v in self.mds[name].modelVariables if v.name == var)

    def outputs(self, name: str) -> list[str]:
        return [v.name for v in self.mds[name].modelVariables if v.causality == "output"
                and v.type == "Real"]


def run_naive(fmus: dict[str, Path], steps: int) -> float:
    """Seconds for the same run with fmpy's per-call wrappers (instantiation included)."""
    start = time.perf_counter()
    naive = _Naive(fmus, {"gain": {"k": 0.5}})
    slaves = naive.slaves
    inputs = {n: [(naive.vr(n, i), (s, o)) for s, o, t, i in LINKS if t == n] for n in ORDER}
    outputs = {n: naive.outputs(n) for n in ORDER}
    out_vrs = {n: [naive.vr(n, o) for o in outputs[n]] for n in ORDER}
    values: dict[tuple[str, str], float] = {}
    rows = []
    try:
        for name, slave in slaves.items():
            slave.instantiate()
            slave.setupExperiment(startTime=0.0, stopTime=steps * H)
            for var, value in naive.params.get(name, {}).items():
                slave.setReal([naive.vr(name, var)], [value])
            slave.enterInitializationMode()
            slave.exitInitializationMode()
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
        for slave in slaves.values():
            slave.terminate()
            slave.freeInstance()
    return time.perf_counter() - start


def run_floor(fmus: dict[str, Path], steps: int) -> float:
    """Seconds for the raw FMI calls alone (1 set, 1 step, 1 get per FMU per step)."""
    start = time.perf_counter()
    naive = _Naive(fmus, {"gain": {"k": 0.5}})
    calls = []
    try:
        for name, slave in naive.slaves.items():
            slave.instantiate()
            slave.setupExperiment(startTime=0.0, stopTime=steps * H)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            ins = [naive.vr(name, i) for s, o, t, i in LINKS if t == name]
            outs = [naive.vr(name, o) for o in naive.outputs(name)]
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
        for slave in naive.slaves.values():
            slave.terminate()
            slave.freeInstance()
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print medians, the ratio and the per-FMU-step costs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="quadfmu_bench_") as tmp:
        fmus = qf_test_build.build_test_fmus(Path(tmp))
        variants = {"master": run_master, "naive": run_naive, "floor": run_floor}
        for fn in variants.values():  # warm up: extraction, imports, page cache
            fn(fmus, 200)
        times: dict[str, list[float]] = {name: [] for name in variants}
        for _ in range(args.repeat):
            for name, fn in variants.items():
                times[name].append(fn(fmus, args.steps))
    n_fmu = len(ORDER)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    print(f"{n_fmu} FMUs, {args.steps} steps, {args.repeat} repetitions (medians)")
    for name, value in med.items():
        per = value / (args.steps * n_fmu) * 1e6
        spread = ", ".join(f"{t:.3f}" for t in times[name])
        print(f"  {name:<7} {value:8.3f} s   {per:6.2f} us per FMU-step   [{spread}]")
    print(f"  naive / master = {med['naive'] / med['master']:.2f}")
    overhead = (med["master"] - med["floor"]) / (args.steps * n_fmu) * 1e6
    naive_overhead = (med["naive"] - med["floor"]) / (args.steps * n_fmu) * 1e6
    print(f"  master overhead over the raw FMI calls: {overhead:.2f} us per FMU-step "
          f"(naive: {naive_overhead:.2f} us)")


if __name__ == "__main__":
    main()

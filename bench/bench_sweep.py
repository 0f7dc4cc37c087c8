"""Benchmark the study engine: Dask LocalCluster vs serial vs a plain process pool.

The same ``--runs`` runs of ``--t-end`` s (a study of the paper's assembly, two
position controllers, the plant's mass and start drawn) are flown, side by side in one
invocation, by:

* ``serial``: :func:`orchestrator.study.sweep.runone.run_one` one after another in
  this process;
* ``dask``: :class:`orchestrator.study.executor.Executor` on a ``--workers``-process
  LocalCluster (one thread each), the FMUs shipped by the worker plugin;
* ``pool``: :class:`concurrent.futures.ProcessPoolExecutor` (spawn) with as many
  processes, the same function.

Every pool is warm (started, and a warm-up run per worker flown) before it is timed;
start-up is reported apart. The fixed cost of a run in a warm worker (task start to
the first step: assembly, instantiation and initialisation of the FMUs) is the
``wall_s`` of a one-step run there, against a ``--flight`` s flight. Order of the
timed variants is interleaved over ``--repeat`` repetitions; medians are printed.

Usage::

    python bench/bench_sweep.py [--runs 40] [--t-end 5] [--workers 2] [--repeat 1]
"""

from __future__ import annotations

import argparse
import itertools
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STUDY = """
name = "bench"
assembly = "{assembly}"
seed = 5
draws = {draws}
t_end = {t_end}
nominal = false
noise = {{ seeds = ["plant.seed"] }}
set = {{ "plant.noise_std" = 0.001 }}
[[variants]]
name = "asmc"
position = "asmc"
[[variants]]
name = "pid"
position = "pid"
[[uncertain]]
param = "plant.m"
dist = "uniform"
mode = "factor"
low = 0.8
high = 1.2
[[uncertain]]
param = "plant.x0"
dist = "uniform"
mode = "offset"
low = -0.2
high = 0.2
"""


def plan_for(folder: Path, draws: int, t_end: float):
    from orchestrator.study.sweep.parse import load_study
    from orchestrator.study.sweep.plan import make_plan

    path = folder / f"bench-{draws}-{t_end}.toml"
    path.write_text(STUDY.format(assembly=(REPO / "assemblies" / "paper.toml").as_posix(),
                                 draws=draws, t_end=t_end))
    return make_plan(load_study(path))


def _pool_init(cache: str) -> None:
    os.environ["QUADFMU_FMU_CACHE"] = cache


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--flight", type=float, default=10.0, help="flight of the fixed-cost ratio")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()

    from orchestrator.study.executor import Executor
    from orchestrator.study.sweep.fmucache import FMUCachePlugin, install
    from orchestrator.study.sweep.runone import run_one

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    cache = tmp / "fmu-cache"
    os.environ["QUADFMU_FMU_CACHE"] = str(cache)
    plan = plan_for(tmp, (args.runs + 1) // 2, args.t_end)
    specs = list(itertools.islice(plan.specs(), args.runs))
    one_step = list(plan_for(tmp, args.workers * 4, 0.001).specs())
    flight = list(itertools.islice(plan_for(tmp, args.workers, args.flight).specs(),
                                   args.workers))
    install(plan.files)
    warm = specs[: args.workers]

    t = time.perf_counter()
    ex = Executor(workers=args.workers, plugins=[FMUCachePlugin(plan.files)], dashboard=False)
    ex.__enter__()
    ex.map(run_one, warm)
    dask_start = time.perf_counter() - t
    t = time.perf_counter()
    pool = ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn"),
                               initializer=_pool_init, initargs=(str(cache),))
    list(pool.map(run_one, warm))
    pool_start = time.perf_counter() - t
    run_one(warm[0])  # warm this process too

    times: dict[str, list[float]] = {"serial": [], "dask": [], "pool": []}
    reference = None
    try:
        for rep in range(args.repeat):
            order = ["serial", "dask", "pool"] if rep % 2 == 0 else ["pool", "dask", "serial"]
            for name in order:
                t = time.perf_counter()
                if name == "serial":
                    out = [run_one(s) for s in specs]
                elif name == "dask":
                    out = ex.map(run_one, specs)
                else:
                    out = list(pool.map(run_one, specs))
                times[name].append(time.perf_counter() - t)
                metrics = [r["rms_ex"] for r in out]
                assert reference is None or metrics == reference, f"{name}: other results"
                reference = metrics
        fixed = [r["wall_s"] for r in ex.map(run_one, one_step)]
        long = [r["wall_s"] for r in ex.map(run_one, flight)]
    finally:
        ex.close()
        pool.shutdown()

    med = {k: statistics.median(v) for k, v in times.items()}
    fixed_s, long_s = statistics.median(fixed), statistics.median(long)
    print(f"{len(specs)} runs of {args.t_end:g} s, {args.workers} workers, "
          f"{args.repeat} repetition(s), medians; every variant gave the same metrics")
    print(f"  start-up (warm-up included): LocalCluster {dask_start:.2f} s, "
          f"process pool {pool_start:.2f} s")
    for k, v in med.items():
        print(f"  {k:<7} {v:8.2f} s  ({v / len(specs):.3f} s per run)")
    print(f"  speed-up serial / dask          {med['serial'] / med['dask']:.2f}  (target >= 1.8)")
    print(f"  dask / process pool             {med['dask'] / med['pool']:.3f}  (target <= 1.05)")
    print(f"  fixed cost of a run in a warm worker {fixed_s * 1e3:.0f} ms = "
          f"{100 * fixed_s / long_s:.2f} % of a {args.flight:g} s flight ({long_s:.2f} s) "
          "(target <= 5 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How long planning a large study takes, and how much memory (docs/sweep.md: its
paragraph "Planning a large study").

Plans a study of ``--variants`` variants (PID position controllers with distinct gains)
and ``--draws`` draws on the paper's assembly: the check of every variant against its
FMUs (``make_plan``), the check of draw 0, the first ``--first`` runs laid out and the
last run located by its id. Prints each phase's wall time and the growth of the peak
resident size (tracemalloc would slow planning down several times; the memory bound
itself is held by a test, tests/study/test_sweep_reliability.py).

Usage::

    python bench/bench_plan.py                       # 10,000 variants, 10,000,000 draws
    python bench/bench_plan.py --variants 100 --draws 1000
"""

from __future__ import annotations

import argparse
import itertools
import resource
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


def study_doc(variants: int, draws: int) -> dict:
    """A study of ``variants`` PID variants, plant.m uniform and plant.x0 normal."""
    paper = (REPO / "assemblies" / "paper.toml").as_posix()
    lines = [f'assembly = "{paper}"', "seed = 1", f"draws = {draws}", "t_end = 1.0",
             "nominal = false"]
    for i in range(variants):
        lines += ["[[variants]]", f'name = "v{i}"', 'position = "pid"',
                  f'set = {{ "position.kp_x" = {1.0 + i * 1e-4!r} }}']
    lines += ["[[uncertain]]", 'param = "plant.m"', 'dist = "uniform"', 'mode = "factor"',
              "low = 0.8", "high = 1.2", "[[uncertain]]", 'param = "plant.x0"',
              'dist = "normal"', 'mode = "offset"', "mean = 0.0", "std = 0.1"]
    return tomllib.loads("\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", type=int, default=10_000)
    ap.add_argument("--draws", type=int, default=10_000_000)
    ap.add_argument("--first", type=int, default=10_000, help="runs laid out")
    args = ap.parse_args()
    from orchestrator.study.sweep.parse import parse_study
    from orchestrator.study.sweep.plan import make_plan, run_id

    doc = study_doc(args.variants, args.draws)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    study = parse_study(doc, "bench.toml")
    t1 = time.perf_counter()
    plan = make_plan(study)
    t2 = time.perf_counter()
    plan.check_first_draw()
    first = list(itertools.islice(plan.specs(), args.first))
    t3 = time.perf_counter()
    last = plan.find(run_id(args.draws - 1, plan.variants[-1].name))
    t4 = time.perf_counter()
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) * 1024  # KiB on Linux
    fmu_bytes = sum(len(raw) for _, raw in plan.files.values())
    assert last is not None and len(first) == min(args.first, plan.n_runs)
    print(f"{args.variants} variants x {args.draws} draws = {plan.n_runs:,} runs")
    print(f"parse {t1 - t0:.2f} s; check every variant {t2 - t1:.2f} s "
          f"({(t2 - t1) / args.variants * 1e3:.1f} ms each); draw 0 and the first "
          f"{len(first):,} runs {t3 - t2:.2f} s; the last run by its id {1e3 * (t4 - t3):.2f} ms")
    print(f"peak resident size grew by {grown / 1e6:.1f} MB (the FMUs' bytes: "
          f"{fmu_bytes / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

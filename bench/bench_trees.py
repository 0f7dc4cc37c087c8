"""The paper's assembly, per-step cost of two checkouts side by side (e.g. before and after
a change of the master or the FMUs).

    python bench/bench_trees.py OLD_CHECKOUT [NEW_CHECKOUT] [--t-end 5] [--repeat 5]

Each run is a fresh process with the checkout's own ``orchestrator`` and ``src`` first on
``PYTHONPATH`` (one process loads FMUs of one build only), flying that checkout's
``assemblies/paper.toml`` with its own ``fmus/`` through ``from orchestrator import
master`` (the API both old and new checkouts have). The runs alternate, so drift of the
machine hits both alike; it prints the median wall time per step of each (instantiation
excluded: the time of ``master.run`` less that of a one-step run) and their ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

RUN = """
import sys, time
from orchestrator import master
a = sys.argv[1]
master.run(a, t_end=0.001)                      # warm: extraction, imports
t = time.perf_counter(); master.run(a, t_end=0.001); one = time.perf_counter() - t
t = time.perf_counter(); master.run(a, t_end=float(sys.argv[2])); full = time.perf_counter() - t
print(full - one)
"""


def per_step(tree: Path, t_end: float) -> float:
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{tree / 'src'}")
    proc = subprocess.run([sys.executable, "-c", RUN, str(tree / "assemblies" / "paper.toml"),
                           str(t_end)], capture_output=True, text=True, env=env, cwd=tree,
                          timeout=900)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {proc.stderr[-2000:]}")
    return float(proc.stdout.strip().splitlines()[-1]) / round(t_end / 1e-3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parents[1])
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    old, new = [], []
    for _ in range(args.repeat):
        old.append(per_step(args.old.resolve(), args.t_end))
        new.append(per_step(args.new.resolve(), args.t_end))
    mo, mn = statistics.median(old), statistics.median(new)
    print(f"paper assembly, {args.t_end:g} s at 1 ms, medians of {args.repeat} alternating runs")
    print(f"  old {args.old}: {mo * 1e6:7.1f} µs per step")
    print(f"  new {args.new}: {mn * 1e6:7.1f} µs per step")
    print(f"  new/old {mn / mo:.3f}")


if __name__ == "__main__":
    main()

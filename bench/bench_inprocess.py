"""What the FMI boundary costs: the paper's assembly as FMUs vs the same laws in-process.

    python bench/bench_inprocess.py [--t-end 5] [--repeat 5]

Both runs read assemblies/paper.toml and produce identical records
(tests/loops/test_inprocess.py); this prints the median wall time per step of
each, side by side in one run, and their ratio.
"""

from __future__ import annotations

import argparse
import statistics
import time

from orchestrator.cosim import master
from orchestrator.cosim.master import RunOptions
from orchestrator.fmubuild.inprocess import run_inprocess
from orchestrator.study.common import PAPER_ASSEMBLY


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    n = round(args.t_end / 1e-3)
    fmi, direct = [], []
    for _ in range(args.repeat):  # interleaved, so drift of the machine hits both alike
        t = time.perf_counter()
        master.run(PAPER_ASSEMBLY, t_end=args.t_end)
        fmi.append((time.perf_counter() - t) / n * 1e6)
        t = time.perf_counter()
        run_inprocess(PAPER_ASSEMBLY, RunOptions(t_end=args.t_end))
        direct.append((time.perf_counter() - t) / n * 1e6)
    f, d = statistics.median(fmi), statistics.median(direct)
    print(f"paper assembly, {n} steps of 1 ms, median of {args.repeat} runs")
    print(f"  FMU assembly (fmpy master, 4 pythonfmu FMUs): {f:7.1f} us/step")
    print(f"  same laws in-process (no FMI):                {d:7.1f} us/step")
    print(f"  ratio FMU / in-process: {f / d:.2f}  (FMI boundary: {f - d:.1f} us/step)")


if __name__ == "__main__":
    main()

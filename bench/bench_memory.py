"""Memory of long runs and of many instantiations (docs/cosim.md, Streaming).

``python bench/bench_memory.py run [T_END]``: peak RSS of ``quadfmu simulate --t-end
T_END`` (default 1000 s) on the paper assembly, in a child process.
``python bench/bench_memory.py cycles [N]``: N (default 500) instantiate-simulate-free
cycles of the paper assembly (0.01 s each) in one process: RSS and ``len(sys.path)``
after 10 cycles and at the end.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


#: ``python -c PEAK_LAUNCHER ARGS`` runs ``quadfmu ARGS`` and prints its own peak RSS
#: (``VmHWM kB``) last on stderr. The child's high-water mark is read, not ``wait4``'s
#: ``ru_maxrss``: Linux folds the RSS a child had before ``exec`` into that figure, and a
#: child forked from a pytest worker starts as large as the worker (389 MB measured in the
#: suite for a run whose own peak was about 160 MB). tests/cosim/test_memory.py uses it.
PEAK_LAUNCHER = """
import atexit, runpy, sys
def peak():
    with open("/proc/self/status") as f:
        kb = next(line.split()[1] for line in f if line.startswith("VmHWM:"))
    print("VmHWM", kb, file=sys.stderr)
atexit.register(peak)
sys.argv = ["quadfmu", *sys.argv[1:]]
runpy.run_module("orchestrator.cli", run_name="__main__")
"""


def run(t_end: float) -> None:
    out = Path(tempfile.mkdtemp(prefix="bench_memory_"))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PEAK_LAUNCHER, "simulate", "--t-end", repr(t_end),
                           "--out", str(out)], cwd=REPO, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    peak = int(proc.stderr.rsplit("VmHWM", 1)[1].split()[0]) / 1024
    size = (out / "result.csv").stat().st_size / 2**20
    print(f"simulate --t-end {t_end:g}: exit {proc.returncode}, peak RSS {peak:.0f} MB, "
          f"result.csv {size:.0f} MB, wall {wall:.1f} s")


def cycles(n: int) -> None:
    from orchestrator.cosim import master

    checked = master.prepare(REPO / "assemblies" / "paper.toml",
                             master.RunOptions(t_end=0.01))
    marks = {}
    for i in range(1, n + 1):
        master.execute(checked)
        if i in (10, n):
            marks[i] = (_rss_mb(), len(sys.path))
    (r10, p10), (rn, pn) = marks[10], marks[n]
    print(f"{n} cycles: RSS {r10:.1f} MB after 10, {rn:.1f} MB after {n} "
          f"(+{rn - r10:.1f} MB, {(rn - r10) * 1024 / (n - 10):.1f} kB/cycle); "
          f"sys.path {p10} -> {pn} entries")


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "run"
    if what == "cycles":
        cycles(int(sys.argv[2]) if len(sys.argv) > 2 else 500)
    else:
        run(float(sys.argv[2]) if len(sys.argv) > 2 else 1000.0)

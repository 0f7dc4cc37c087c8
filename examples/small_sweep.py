"""A small robustness sweep through the Python API (docs/own-component.md).

    python examples/small_sweep.py [--t-end 20] [--draws 8] [--workers 2] [--out DIR]

Draws the plant's mass (1.5 kg ± 10 %, uniform) from a seeded numpy
Generator, flies each draw with PositionASMC and with PositionPID on Dask workers
(``orchestrator.study.executor.Executor``: a LocalCluster on 127.0.0.1, one flight per
worker process at a time) and writes ``runs.csv``, ``sweep.png`` (a box plot per
controller) and ``summary.json``. ``quadfmu sweep STUDY.toml`` does this at scale from a
study file (docs/sweep.md), with a journal, resume and a report.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import options, pyplot  # noqa: E402

from orchestrator.study.common import Flight  # noqa: E402
from orchestrator.study.executor import Executor  # noqa: E402

CONTROLLERS = ("asmc", "pid")


def fly_one(flight: Flight) -> dict:
    """One flight on a worker: its RMS errors (module level, so a worker can run it)."""
    from orchestrator.cosim.master import SimulationError
    from orchestrator.study import metrics
    from orchestrator.study.common import fly

    try:
        m = metrics.compute(fly(flight))
    except SimulationError as e:
        return {"label": flight.label, "status": f"failed: {e}"}
    return {"label": flight.label, "status": "ok",
            **{k: m[k] for k in ("rms_ex", "rms_ey", "rms_ez")}}


def extra(p):
    p.add_argument("--draws", type=int, default=8, help="draws (default: %(default)s)")
    p.add_argument("--workers", type=int, default=2,
                   help="Dask worker processes; 1 = in this process (default: %(default)s)")
    p.add_argument("--seed", type=int, default=2024,
                   help="seed of the draws (default: %(default)s)")


def main() -> int:
    args = options("small_sweep", 20.0, __doc__, extra)
    if args.draws < 1 or args.workers < 1:
        sys.exit(f"small_sweep: --draws {args.draws} and --workers {args.workers} must be >= 1")
    rng = np.random.default_rng(args.seed)
    mass = rng.uniform(1.35, 1.65, args.draws)  # the plant: 1.5 kg +- 10 %
    flights = [Flight(position=c, t_end=args.t_end, label=f"{c}:{i}",
                      params={"plant.m": float(mass[i])})
               for i in range(args.draws) for c in CONTROLLERS]
    with Executor(workers=args.workers) as ex:
        rows = ex.map(fly_one, flights)
    for row, f in zip(rows, flights, strict=True):
        row["plant.m"] = f.params["plant.m"]
    with open(args.out / "runs.csv", "w", newline="") as fh:
        fields = ["label", "plant.m", "status", "rms_ex", "rms_ey", "rms_ez"]
        w = csv.DictWriter(fh, fieldnames=fields, restval="")
        w.writeheader()
        w.writerows(rows)
    ok = {c: [r for r in rows if r["label"].startswith(c + ":") and r["status"] == "ok"]
          for c in CONTROLLERS}
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.6))
    for ax, a in zip(axes, ("x", "y", "z"), strict=True):
        ax.boxplot([[r[f"rms_e{a}"] for r in ok[c]] or [np.nan] for c in CONTROLLERS])
        ax.set_xticks(range(1, len(CONTROLLERS) + 1), CONTROLLERS)
        ax.set_ylabel(f"RMS e_{a} [m]")
    fig.suptitle(f"{args.draws} draws of the plant's mass (1.35-1.65 kg), {args.t_end:g} s each")
    fig.tight_layout()
    fig.savefig(args.out / "sweep.png", dpi=100)
    summary = {c: {"runs": len(ok[c]),
                   "median_rms_ez": float(np.median([r["rms_ez"] for r in ok[c]]))
                   if ok[c] else None} for c in CONTROLLERS}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())

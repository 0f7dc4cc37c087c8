"""Fly the paper's assembly from Python and plot it (docs/own-component.md).

    python examples/paper_from_python.py [--t-end 100] [--out DIR]

``master.run("paper")`` flies the packaged assembly (its Fig. 2: trajectory, PositionASMC,
AttitudeMFISMC, plant; 1 ms Gauss-Seidel). The record is a numpy structured array with a
``time`` field and one ``component.output`` field per recorded output, in SI units
(angles in rad). Writes ``paper.png`` (path and position errors) and ``summary.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import options, pyplot  # noqa: E402

from orchestrator.cosim import master  # noqa: E402
from orchestrator.study import metrics  # noqa: E402


def main() -> int:
    args = options("paper_from_python", 100.0, __doc__)
    rec = master.run("paper", t_end=args.t_end)
    m = metrics.compute(rec)  # the same figures as `quadfmu simulate` writes
    t = rec["time"]
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax1.plot(rec["trajectory.xd"], rec["trajectory.yd"], "k--", lw=1, label="reference")
    ax1.plot(rec["plant.x"], rec["plant.y"], lw=1.2, label="flown")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.set_aspect("equal", "datalim")
    ax1.legend()
    for a in ("x", "y", "z"):
        ax2.plot(t, rec[f"trajectory.{a}d"] - rec[f"plant.{a}"], lw=1, label=f"e_{a}")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("position error [m]")
    ax2.legend()
    fig.suptitle(f"The paper's assembly, {t[-1]:g} s: PositionASMC + AttitudeMFISMC")
    fig.tight_layout()
    fig.savefig(args.out / "paper.png", dpi=100)
    summary = {"t_end": float(t[-1]), "rows": len(rec),
               **{k: m[k] for k in ("rms_ex", "rms_ey", "rms_ez")},
               "max_abs_phi_deg": float(np.degrees(np.abs(rec["plant.phi"]).max()))}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"RMS e_x {m['rms_ex']:.5f}  e_y {m['rms_ey']:.5f}  e_z {m['rms_ez']:.5f} m; "
          f"wrote {args.out}/paper.png, summary.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())

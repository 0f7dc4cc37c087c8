"""Swap a controller and fly both (docs/own-component.md).

    python examples/swap_controller.py [--t-end 30] [--out DIR] [--position pid]

Loads the packaged paper assembly as an object, replaces the FMU of its ``position`` role
(``Assembly.with_role_fmu``: one of ours by file name, or the path of your own FMU with
the role's ports, docs/ports.md) and flies the original and the swapped assembly. The CLI
does the same with ``quadfmu simulate --position pid`` (or ``--position my.fmu``).
Writes ``swap.png`` and ``summary.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import options, pyplot  # noqa: E402

from orchestrator.cosim import master  # noqa: E402
from orchestrator.cosim.system.load import load_assembly  # noqa: E402
from orchestrator.study import metrics  # noqa: E402

OURS = {"asmc": "PositionASMC.fmu", "pid": "PositionPID.fmu", "bs": "PositionBS.fmu",
        "smc": "PositionSMC.fmu"}


def extra(p):
    p.add_argument("--position", default="pid",
                   help="one of asmc, pid, bs, smc, or the path of an .fmu with the position "
                        "role's ports (default: %(default)s)")


def main() -> int:
    args = options("swap_controller", 30.0, __doc__, extra)
    paper = load_assembly("paper", check=False)
    fmu = OURS.get(args.position, str(Path(args.position).resolve()))
    swapped, dropped = paper.with_role_fmu("position", fmu)
    for comp, names in dropped.items():
        if names:
            print(f"{comp}: {fmu} does not declare {', '.join(names)}; dropped")
    runs = {"PositionASMC (paper)": paper, f"{Path(fmu).stem} (swapped in)": swapped}
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    summary = {}
    for label, assembly in runs.items():
        rec = master.run(assembly, t_end=args.t_end)
        m = metrics.compute(rec)
        summary[label] = {k: m[k] for k in ("rms_ex", "rms_ey", "rms_ez", "effort_M")}
        for ax, a in zip(axes, ("x", "y", "z"), strict=True):
            ax.plot(rec["time"], rec[f"trajectory.{a}d"] - rec[f"plant.{a}"], lw=1, label=label)
            ax.set_ylabel(f"e_{a} [m]")
    axes[0].legend()
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Position errors, the paper's position controller and the one swapped in")
    fig.tight_layout()
    fig.savefig(args.out / "swap.png", dpi=100)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for label, m in summary.items():
        print(f"{label}: RMS e_x {m['rms_ex']:.5f}  e_y {m['rms_ey']:.5f}  "
              f"e_z {m['rms_ez']:.5f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

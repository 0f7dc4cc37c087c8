"""Write a disturbance FMU, build it, connect it to the plant and fly it
(docs/own-component.md).

    python examples/wind_gust.py [--t-end 8] [--out DIR]

1. builds ``wind_gust/quadfmu_example_wind_gust.py`` into ``DIR/WindGust.fmu`` with
   pythonfmu (``pythonfmu build -f ...`` does the same from a shell);
2. writes ``DIR/gust.toml``: the paper's assembly plus a component ``gust`` whose force
   goes straight into the plant's disturbance inputs ``Fd_x Fd_y Fd_z`` and which reads
   the plant's world velocity; ``gust`` steps last (docs/timing.md, Disturbance inputs);
   quadfmu's own FMUs are found among the packaged ones, the gust in the file's folder;
3. flies it, and the paper's assembly without the gust, and plots both.

Writes ``WindGust.fmu``, ``gust.toml``, ``gust.png``, ``result.csv`` (the gust run) and
``summary.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import options, pyplot  # noqa: E402

from orchestrator.cosim import master, record  # noqa: E402
from orchestrator.resources import assembly_file  # noqa: E402
from orchestrator.study import metrics  # noqa: E402

SCRIPT = HERE / "wind_gust" / "quadfmu_example_wind_gust.py"
#: what the gust adds to the paper's assembly; the gust starts at 2 s
GUST = """
[components.gust]
fmu = "WindGust.fmu"

[components.gust.parameters]
t_gust = 2.0
duration = 2.0
v_peak = 4.0
heading = 0.7854

[[connections]]
from = "gust"
to = "plant"
signals = ["Fd_x", "Fd_y", "Fd_z"]

[[connections]]
from = "plant"
to = "gust"
signals = ["vx", "vy", "vz"]
"""


def build_gust(out: Path) -> Path:
    """Build the gust FMU with pythonfmu into ``out``; returns its path."""
    from pythonfmu.builder import FmuBuilder

    old = list(sys.path)
    try:  # pythonfmu's build adds the script's folder to sys.path
        return Path(FmuBuilder.build_FMU(SCRIPT, dest=out))
    finally:
        sys.path[:] = old


def write_assembly(out: Path) -> Path:
    """The paper's assembly with the gust, as ``out/gust.toml``."""
    text = assembly_file("paper").read_text()
    text = text.replace('name = "paper"', 'name = "paper_with_gust"')
    text = text.replace('fmu_dir = "../fmus"', 'fmu_dir = "."')  # the gust; ours: packaged
    text = text.replace('order = ["position", "attitude", "plant", "trajectory"]',
                        'order = ["position", "attitude", "plant", "trajectory", "gust"]')
    if '"gust"]' not in text:
        raise RuntimeError("the paper's assembly changed: its order line was not found")
    path = out / "gust.toml"
    path.write_text(text + GUST)
    return path


def main() -> int:
    args = options("wind_gust", 8.0, __doc__)
    fmu = build_gust(args.out)
    print(f"built {fmu}")
    assembly = write_assembly(args.out)
    calm = master.run("paper", t_end=args.t_end)
    gusty = master.run(assembly, t_end=args.t_end)
    record.write_csv(gusty, args.out / "result.csv")
    t = gusty["time"]
    dev = {}
    for label, rec in (("calm", calm), ("gust", gusty)):
        e = np.hypot(rec["trajectory.xd"] - rec["plant.x"], rec["trajectory.yd"] - rec["plant.y"])
        dev[label] = e
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    ax1.plot(t, gusty["gust.Fd_x"], label="Fd_x")
    ax1.plot(t, gusty["gust.Fd_y"], label="Fd_y")
    ax1.set_ylabel("gust force [N]")
    ax1.legend()
    for label, e in dev.items():
        ax2.plot(t, e, lw=1, label=label)
    ax2.set_ylabel("horizontal error [m]")
    ax2.set_xlabel("t [s]")
    ax2.legend()
    ax1.set_title("A 4 m/s gust from 2 s to 4 s on the paper's assembly (WindGust.fmu -> plant)")
    fig.tight_layout()
    fig.savefig(args.out / "gust.png", dpi=100)
    summary = {"t_end": float(t[-1]),
               "max_force_N": float(np.hypot(gusty["gust.Fd_x"], gusty["gust.Fd_y"]).max()),
               # from the gust's peak (3 s) on: the calm run has settled by then
               "max_horizontal_error_after_3s_m": {k: float(v[t >= 3.0].max(initial=0.0))
                                                   for k, v in dev.items()},
               "rms_ex_gust": metrics.compute(gusty)["rms_ex"],
               "rms_ex_calm": metrics.compute(calm)["rms_ex"]}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    after = summary["max_horizontal_error_after_3s_m"]
    print(f"max horizontal error after 3 s: calm {after['calm']:.4f} m, with the gust "
          f"{after['gust']:.4f} m; wrote {args.out}/gust.png, summary.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())

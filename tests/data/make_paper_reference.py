"""Regenerate tests/data/paper_10s.csv: the default assembly flown 10 s (every 20th row).

    python tests/data/make_paper_reference.py [--fmu-dir DIR]

Only when a change of the flown result is intended; say why in the commit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
COLUMNS = ("plant.x", "plant.y", "plant.z", "plant.phi", "plant.theta", "plant.psi",
           "plant.p", "plant.q", "plant.r", "position.T", "position.phid", "position.thetad",
           "attitude.Mx", "attitude.My", "attitude.Mz", "plant.saturated")
EVERY = 20
T_END = 10.0


def reference(fmu_dir=None) -> np.ndarray:
    from orchestrator.cosim import master
    from orchestrator.study.common import PAPER_ASSEMBLY

    rec = master.run(PAPER_ASSEMBLY, t_end=T_END, fmu_dir=fmu_dir)
    keep = rec[["time", *COLUMNS]][::EVERY]
    return np.asarray(keep)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmu-dir", default=None)
    args = ap.parse_args()
    from orchestrator.cosim.record import write_csv

    write_csv(reference(args.fmu_dir), HERE / "paper_10s.csv")
    print(f"wrote {HERE / 'paper_10s.csv'}")


if __name__ == "__main__":
    main()

"""Per-step cost of each pure law (no FMI), medians of several timed runs.

    python bench/bench_laws.py [--repeat 7] [--number 20000]

Every law runs with its FMU's default parameters on inputs it can follow for the
whole run (``repeat x number`` steps of h = 1 ms, state and time carried on from one
run to the next):

- the controllers replay the inputs they saw in the paper's closed loop, the
  recorded ``tests/data/regress/<FMU>_in.csv`` (2 s, one row every 5 ms, each row
  held for 5 steps), cycled;
- the plant gets the hover command ``T = m g, M = 0`` from a level start
  (``phi0 = theta0 = 0``), so it stays near its start (d1 only drifts it by about
  0.06 m/s) however long the run;
- the trajectory has no inputs.

The budget per law is in the range of one FMI call into a pythonfmu FMU (5-8 us
per call, three calls per FMU per step); ``bench/bench_inprocess.py`` measures the
FMI boundary itself.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import statistics
import time
from pathlib import Path

from orchestrator.fmubuild.catalogue import FMUS

H = 1e-3
REGRESS = Path(__file__).resolve().parents[1] / "tests" / "data" / "regress"
#: plant parameters of the bench run (level start, so hover is an equilibrium of the attitude)
PLANT_PARAMS = {"phi0": 0.0, "theta0": 0.0}


def recorded_inputs(name: str, n_in: int) -> list[list[float]]:
    """The closed-loop inputs of FMU ``name`` at h: each recorded row held until the next."""
    with open(REGRESS / f"{name}_in.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    if len(header) != n_in + 1:
        raise SystemExit(f"{name}: {REGRESS / (name + '_in.csv')} has {len(header) - 1} inputs, "
                         f"the FMU {n_in}")
    times = [float(r[0]) for r in rows]
    stride = round((times[1] - times[0]) / H)
    return [[float(x) for x in r[1:]] for r in rows for _ in range(stride)]


def law_and_inputs(spec):
    """The law of one FMU (default parameters) and the input cycle it is driven with."""
    cls = getattr(importlib.import_module(spec.module), spec.name)
    obj = cls(instance_name="bench")
    params = obj.params()
    n_in = len(cls.INPUTS)
    if spec.name == "QuadrotorPlant":
        params.update(PLANT_PARAMS)
        law = obj.make_law(params)
        return law, [[params["m"] * params["g"], 0.0, 0.0, 0.0]]
    law = obj.make_law(params)
    if n_in == 0:
        return law, [[]]
    return law, recorded_inputs(spec.name, n_in)


def time_law(law, cycle, number: int, repeat: int) -> float:
    """Median seconds per step over ``repeat`` runs of ``number`` steps."""
    us = [cycle[k % len(cycle)] for k in range(number)]
    step = law.step
    k = 0
    per_step = []
    for _ in range(repeat):
        t = k * H
        t0 = time.perf_counter()
        for u in us:
            step(t, H, u)
            t += H
        per_step.append((time.perf_counter() - t0) / number)
        k += number
    return statistics.median(per_step)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--number", type=int, default=20000)
    args = ap.parse_args()
    print(f"{'law':<16} {'us/step':>8}  (median of {args.repeat} x {args.number} steps)")
    for spec in FMUS:
        law, cycle = law_and_inputs(spec)
        s = time_law(law, cycle, args.number, args.repeat)
        print(f"{spec.name:<16} {s * 1e6:8.2f}")


if __name__ == "__main__":
    main()

"""Per-step cost of each pure law (no FMI), medians of several timeit runs.

    python bench/bench_laws.py [--repeat 7] [--number 20000]

The budget per law is in the range of one FMI call into a pythonfmu FMU (5-8 us
per call, three calls per FMU per step); `bench/bench_inprocess.py` measures the
FMI boundary itself.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import timeit

from orchestrator.fmubuild.catalogue import FMUS

H = 1e-3
# representative inputs near the paper's circle (position laws: reference + vehicle)
POS_U = [0.45, 0.05, 1.0, 0.0, 0.078, 0.0, -0.012, 0.0, 0.049, 0.0, 0.157, 0.0,
         0.44, 0.06, 0.98, 0.01, 0.07, 0.02]
ATT_U = [0.01, -0.02, 0.1, 0.15, 0.0, 0.012, -0.018, 0.1, 0.05, -0.02, 0.1]
INPUTS = {"QuadrotorPlant": [1.5 * 9.81, 0.0, 0.0, 0.0], "Trajectory": []}


def law_for(spec):
    cls = getattr(importlib.import_module(spec.module), spec.name)
    obj = cls(instance_name="bench")
    law = obj.make_law(obj.params())
    n_in = len(cls.INPUTS)
    u = INPUTS.get(spec.name, POS_U if n_in == 18 else ATT_U)
    return law, list(u)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--number", type=int, default=20000)
    args = ap.parse_args()
    print(f"{'law':<16} {'us/step':>8}  (median of {args.repeat} x {args.number} steps)")
    for spec in FMUS:
        law, u = law_for(spec)
        state = {"k": 0}

        def step(law=law, u=u, state=state):
            state["k"] += 1
            law.step(state["k"] * H, H, u)

        times = timeit.repeat(step, number=args.number, repeat=args.repeat)
        us = statistics.median(times) / args.number * 1e6
        print(f"{spec.name:<16} {us:8.2f}")


if __name__ == "__main__":
    main()

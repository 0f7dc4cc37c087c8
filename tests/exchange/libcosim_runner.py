"""Run an SSP archive in libcosim (libcosimpy) and save chosen outputs after every step.

Run as a subprocess that never imports a quadfmu package (docs/tools.md, Shared
interpreter: libcosim loads the
pythonfmu FMUs into this Python process, and a process that imported the package would
make them use that copy)::

    python libcosim_runner.py job.json result.npz

``job.json``::

    {"ssp": ".../paper.ssp", "step_ns": 1000000, "n_steps": 2000,
     "outputs": {"plant": ["x", "y", ...], ...}}

``result.npz`` holds ``time`` (s, after each step) and one array per ``component.output``:
row j is the value read after step j+1 (so row j is at t_{j+1}); ``origins`` (JSON) gives
the file each quadfmu package was imported from (the FMUs' own resources, or None).
Everything libcosim created is released in a ``finally``, on every path.
"""

from __future__ import annotations

import gc
import json
import sys
from pathlib import Path

import numpy as np
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

BUNDLED = ("fmu_base", "plant_fmu", "controller_fmu", "orchestrator")


def main(job_path: str, out_path: str) -> int:
    job = json.loads(Path(job_path).read_text())
    log_output_level(CosimLogLevel.WARNING)  # libcosim's warnings: ignored parameters
    execution = observer = None
    try:
        execution = CosimExecution.from_ssp_file(job["ssp"], step_size=int(job["step_ns"]))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        refs: dict[str, tuple[int, list[int], list[str]]] = {}
        for comp, names in job["outputs"].items():
            index = execution.slave_index_from_instance_name(comp)
            if index is None:
                raise RuntimeError(f"libcosim has no slave {comp!r}")
            by_name = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
            missing = [n for n in names if n not in by_name]
            if missing:
                raise RuntimeError(f"libcosim: {comp} has no variables {missing}")
            refs[comp] = (index, [by_name[n] for n in names], names)
        n = int(job["n_steps"])
        rows = {f"{c}.{o}": np.empty(n) for c, (_, _, names) in refs.items() for o in names}
        time = np.empty(n)
        for j in range(n):
            if not execution.step():
                raise RuntimeError(f"libcosim: step {j} failed: {execution.status()}")
            time[j] = execution.status().current_time * 1e-9
            for comp, (index, vrs, names) in refs.items():
                values = observer.last_real_values(index, vrs)
                for name, value in zip(names, values, strict=True):
                    rows[f"{comp}.{name}"][j] = value
        origins = {m: getattr(sys.modules.get(m), "__file__", None) for m in BUNDLED}
        np.savez(out_path, time=time, origins=json.dumps(origins), **rows)
    finally:
        del execution  # cosim_execution_destroy: frees every FMU instance
        del observer
        gc.collect()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))

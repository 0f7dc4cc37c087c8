"""Drive ONE FMU alone through fmpy, as a user of another tool would.

Run as a subprocess: it never imports any quadfmu package (SPEC §10: a process
that imported the package would make the FMU use that copy instead of its
bundled one), and it checks at the end that every bundled package the FMU
imported came from the FMU's own ``resources`` folder.

Usage::

    python fmu_driver.py job.json result.npz

``job.json``::

    {"fmu": "...fmu", "params": {"m": 1.2, "seed": 3}, "t0": 0.0, "h": 0.001,
     "inputs": [[...], ...]            # one row per step, in "input_names" order
     "input_names": ["T", "Mx", ...],
     "outputs": ["x", ...],             # default: every output
     "save_at": 5, "restore": true}     # optional: save the FMU state before step 5,
                                        # run to the end, restore, rerun 5..end

``result.npz`` holds ``y`` (rows: outputs at t0 then after every step),
``y_replay`` (after restore), ``status`` (0 ok), ``log`` (the driver's
messages; the FMU's own log goes to stdout) and ``foreign`` (bundled packages
that were NOT loaded from the FMU's resources, as JSON: must be ``{}``).
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

BUNDLED = ("fmu_base", "plant_fmu", "controller_fmu")


def main(job_path: str, out_path: str) -> int:
    job = json.loads(Path(job_path).read_text())
    md = read_model_description(job["fmu"])
    unzip = extract(job["fmu"])
    vars_ = {v.name: v for v in md.modelVariables}
    outputs = job.get("outputs") or [v.name for v in md.modelVariables if v.causality == "output"]
    out_vr = [vars_[n].valueReference for n in outputs]
    in_vr = [vars_[n].valueReference for n in job.get("input_names", [])]
    inputs = np.asarray(job.get("inputs", []), dtype=float)
    n_steps = int(job.get("n_steps", len(inputs)))
    t0, h = float(job.get("t0", 0.0)), float(job["h"])
    log = []  # the FMU's messages go to stdout through fmpy's default logger

    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="driver")
    status = 0
    y = []
    y_replay = []
    try:
        fmu.instantiate(loggingOn=True)
        try:
            fmu.setupExperiment(startTime=t0)
            for name, value in job.get("params", {}).items():
                v = vars_[name]
                if v.type == "Integer":
                    fmu.setInteger([v.valueReference], [int(value)])
                else:
                    fmu.setReal([v.valueReference], [float(value)])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            y.append(fmu.getReal(out_vr))
            state = None
            save_at = job.get("save_at")
            for k in range(n_steps):
                if save_at is not None and k == save_at:
                    state = fmu.getFMUstate()
                if in_vr:
                    fmu.setReal(in_vr, list(inputs[k]))
                fmu.doStep(t0 + k * h, h)
                y.append(fmu.getReal(out_vr))
            if state is not None and job.get("restore"):
                fmu.setFMUstate(state)
                for k in range(save_at, n_steps):
                    if in_vr:
                        fmu.setReal(in_vr, list(inputs[k]))
                    fmu.doStep(t0 + k * h, h)
                    y_replay.append(fmu.getReal(out_vr))
                fmu.freeFMUstate(state)
        except Exception as e:  # an FMI error: report it, still free the instance
            status = 1
            log.append(f"driver: {e}")
        finally:
            try:
                fmu.terminate()
            except Exception:
                pass
            fmu.freeInstance()
    finally:
        pass
    # every bundled package must come from this FMU's resources
    res = (Path(unzip) / "resources").resolve()
    origins = {p: getattr(sys.modules.get(p), "__file__", None) for p in BUNDLED}
    foreign = {p: f for p, f in origins.items() if f and res not in Path(f).resolve().parents}
    np.savez(out_path, y=np.asarray(y, dtype=float), y_replay=np.asarray(y_replay, dtype=float),
             status=status, log=np.asarray(log, dtype=object), outputs=np.asarray(outputs),
             foreign=json.dumps(foreign))
    release_pythonfmu(Path(unzip) / "binaries")
    shutil.rmtree(unzip, ignore_errors=True)
    return 0


def release_pythonfmu(binaries: Path) -> None:
    """Release pythonfmu 0.7.0's interpreter state before exit.

    Its library cannot be unloaded, and at process exit its C++ static destructor
    and its ``finalizePythonInterpreter`` run in the wrong order (a use after free
    that can abort the process: "corrupted double-linked list"). Calling the
    exported function first, while Python still runs, leaves nothing for the late
    call. ``orchestrator.fmu`` does the same from an atexit hook.
    """
    for lib_path in binaries.rglob("*.so"):
        try:
            lib = ctypes.CDLL(str(lib_path), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
            fn = lib.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [], None
        fn()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))

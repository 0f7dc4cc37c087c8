"""Drive ONE FMU alone through fmpy, as a user of another tool would.

Run as a subprocess: it never imports any quadfmu package (a process that imported
the package would make the FMU use that copy instead of its bundled one), and it
checks at the end that every bundled package the FMU imported came from the FMU's
own ``resources`` folder.

Usage::

    python fmu_driver.py job.json result.npz

``job.json``::

    {"fmu": "...fmu", "params": {"m": 1.2, "seed": 3}, "t0": 0.0, "h": 0.001,
     "inputs": [[...], ...]            # one row per step, in "input_names" order
     "input_names": ["T", "Mx", ...],
     "outputs": ["x", ...],             # default: every output
     "save_at": 5, "restore": true}     # optional: save the FMU state before step 5,
                                        # run to the end, restore, rerun 5..end

or, instead of that life cycle, a *script* of FMI calls made as written, as a host that
drives the FMU wrongly would (value references as names or as numbers)::

    {"fmu": "...fmu", "script": [["setupExperiment", 0.0], ["setReal", ["x", 99999], [1.0, 2.0]],
     ["setInteger", ["m"], [3]], ["enterInitializationMode"], ["exitInitializationMode"],
     ["getReal", ["x", 99999]], ["getInteger", ["seed"]], ["doStep", 0.0, 0.001],
     ["getFMUstate"], ["setFMUstate"], ["deSerializeFMUstate", "not a state"],
     ["terminate"]],
     "keep_going": false}               # true: go on after Error or Fatal, and still
                                        # terminate and free (a careless host)

Every call of the script is made even when an earlier one returned Discard; an Error or
Fatal ends the script unless ``keep_going``. ``returns`` (JSON) holds ``[call, values]``
of every getter of the script (and of ``serializeFMUstate``: the byte count). The state
calls use one slot: ``getFMUstate`` and ``deSerializeFMUstate`` fill it, ``setFMUstate``
reads it, ``serializeFMUstate`` serialises it.

``{"fmu": "...fmu", "runs": [job, job, ...]}`` makes each job, life cycle or script, on a
fresh instance in the same process, one after the other; ``runs`` (JSON) then holds each
run's ``failure``, ``calls``, ``messages`` and ``returns``.

``result.npz`` holds

* ``y`` (rows: outputs at t0 then after every step), ``y_replay`` (after restore);
* ``status``: 0 when every call returned OK or Warning, 1 otherwise;
* ``failure`` (JSON): the call that stopped the run, ``{"call": "fmi2DoStep",
  "status": "Discard", "time": 0.0, "step": 0}`` (``step`` is None outside the step
  loop), or ``null``. A failure that is not an FMI status (the driver's own error)
  has ``"status": "exception"`` and the Python error in ``"error"``;
* ``calls`` (JSON): ``[call, status, time]`` of every FMI call that returns a status,
  in order, except the ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` of the step
  loop that returned OK (those are only counted, in ``counts``): the whole life cycle
  (set-up, parameters, initialisation, the t0 outputs, terminate) and every call that
  did not return OK;
* ``counts`` (JSON): how often each FMI function was called;
* ``messages`` (JSON): the FMU's own log, ``[status, category, message, call, time]``
  with the FMI call during which it arrived;
* ``sys_path``: the length of ``sys.path`` before the first instantiation and after the
  last run;
* ``log`` (the driver's messages) and ``foreign`` (bundled packages that were NOT
  loaded from the FMU's resources, as JSON: must be ``{}``).

After a failure the instance is released as FMI 2.0 allows: terminate and free after
Discard (or Warning), free only after Error, no call at all after Fatal.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

BUNDLED = ("fmu_base", "plant_fmu", "controller_fmu")
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
STEP_CALLS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
ERROR, FATAL = 3, 4


def status_name(code: int) -> str:
    return STATUS[code] if 0 <= code < len(STATUS) else f"status {code}"


class FMU2RecordingSlave(FMU2Slave):
    """fmpy's FMU2Slave that records every FMI call's status and the FMU's log.

    fmpy's ``_call`` raises ``fmpy.fmi1.FMICallException`` (``.function``,
    ``.status``) for a status above Warning and returns the status otherwise; both
    paths are recorded here with the driver's current time and step. (The class name
    must start with ``FMU2``: fmpy picks the prefix of the functions it loads from it.)
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.calls: list[list] = []
        self.counts: Counter = Counter()
        self.messages: list[list] = []
        self.current = "fmi2Instantiate"
        self.time: float | None = None
        self.step: int | None = None
        self.worst = 0
        self.terminated = False
        self.returns: list[list] = []

    def _call(self, fname, *args):
        self.current = fname
        if fname == "fmi2Terminate":
            self.terminated = True
        self.counts[fname] += 1
        returns_status = self._functions[fname].restype == ctypes.c_int
        try:
            res = super()._call(fname, *args)
        except FMICallException as e:
            self._record(fname, e.status)
            raise
        if returns_status:
            self._record(fname, res)
        return res

    def _record(self, fname: str, status: int) -> None:
        self.worst = max(self.worst, status)
        if status != 0 or self.step is None or fname not in STEP_CALLS:
            self.calls.append([fname, status_name(status), self.time])

    def on_log(self, _env, _instance, status, category, message) -> None:
        try:
            self.messages.append([
                status_name(int(status)),
                category.decode("utf-8", "replace") if category else "",
                message.decode("utf-8", "replace") if message else "",
                self.current,
                self.time,
            ])
        except Exception:  # never let an exception cross the C boundary
            pass


def run_job(fmu: FMU2RecordingSlave, job: dict, vars_: dict, in_vr: list, out_vr: list,
            y: list, y_replay: list, log: list) -> dict | None:
    """Set up, initialise and step the instance; return the failure (or None).

    ``y`` and ``y_replay`` receive the output rows reached, also on a failure.
    """
    inputs = np.asarray(job.get("inputs", []), dtype=float)
    n_steps = int(job.get("n_steps", len(inputs)))
    t0, h = float(job.get("t0", 0.0)), float(job["h"])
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
            fmu.time, fmu.step = t0 + k * h, k
            if save_at is not None and k == save_at:
                state = fmu.getFMUstate()
            if in_vr:
                fmu.setReal(in_vr, list(inputs[k]))
            fmu.doStep(fmu.time, h)
            y.append(fmu.getReal(out_vr))
        if state is not None and job.get("restore"):
            fmu.setFMUstate(state)
            for k in range(save_at, n_steps):
                fmu.time, fmu.step = t0 + k * h, k
                if in_vr:
                    fmu.setReal(in_vr, list(inputs[k]))
                fmu.doStep(fmu.time, h)
                y_replay.append(fmu.getReal(out_vr))
            fmu.freeFMUstate(state)
    except FMICallException as e:
        log.append(f"driver: {e}")
        return {"call": e.function, "status": status_name(e.status), "time": fmu.time,
                "step": fmu.step}
    except Exception as e:  # the driver's own failure: report it, still free the instance
        log.append(f"driver: {type(e).__name__}: {e}")
        return {"call": fmu.current, "status": "exception", "time": fmu.time,
                "step": fmu.step, "error": f"{type(e).__name__}: {e}"}
    return None


def run_script(fmu: FMU2RecordingSlave, job: dict, vars_: dict, log: list) -> dict | None:
    """Make the calls of ``job["script"]`` as written; return the first failure (or None).

    A failure is the first call that returned anything but OK or Warning; the script goes
    on after Discard, and after Error or Fatal too with ``keep_going``.
    """
    def vrs(refs):
        return [vars_[r].valueReference if isinstance(r, str) else int(r) for r in refs]

    first = None
    slot = None
    for op, *args in job["script"]:
        fmu.time = args[0] if op == "doStep" else fmu.time
        try:
            if op == "setupExperiment":
                fmu.setupExperiment(startTime=float(args[0]))
            elif op in ("setReal", "setInteger"):
                cast = float if op == "setReal" else int
                getattr(fmu, op)(vrs(args[0]), [cast(x) for x in args[1]])
            elif op in ("getReal", "getInteger"):
                fmu.returns.append([op, list(getattr(fmu, op)(vrs(args[0])))])
            elif op == "doStep":
                fmu.doStep(float(args[0]), float(args[1]))
            elif op == "getFMUstate":
                slot = fmu.getFMUstate()
            elif op == "setFMUstate":
                fmu.setFMUstate(slot)
            elif op == "serializeFMUstate":
                fmu.returns.append([op, len(fmu.serializeFMUstate(slot))])
            elif op == "deSerializeFMUstate":
                slot = fmu.deSerializeFMUstate(args[0].encode())
            elif op in ("enterInitializationMode", "exitInitializationMode", "terminate"):
                getattr(fmu, op)()
            else:
                raise ValueError(f"unknown script call {op!r}")
        except FMICallException as e:
            log.append(f"driver: {e}")
            first = first or {"call": e.function, "status": status_name(e.status),
                              "time": fmu.time, "step": None}
            if e.status >= ERROR and not job.get("keep_going"):
                break
        except Exception as e:
            log.append(f"driver: {type(e).__name__}: {e}")
            return first or {"call": fmu.current, "status": "exception", "time": fmu.time,
                             "step": None, "error": f"{type(e).__name__}: {e}"}
    return first


def one_run(job: dict, md, unzip: str, log: list) -> dict:
    """Instantiate, run ``job`` (life cycle or script), release; the run's record."""
    vars_ = {v.name: v for v in md.modelVariables}
    outputs = job.get("outputs") or [v.name for v in md.modelVariables if v.causality == "output"]
    out_vr = [vars_[n].valueReference for n in outputs]
    in_vr = [vars_[n].valueReference for n in job.get("input_names", [])]
    t0 = float(job.get("t0", 0.0))

    fmu = FMU2RecordingSlave(guid=md.guid, unzipDirectory=unzip,
                         modelIdentifier=md.coSimulation.modelIdentifier,
                         instanceName="driver")
    callbacks = fmi2CallbackFunctions()
    logger = fmi2CallbackLoggerTYPE(fmu.on_log)
    callbacks.logger = logger
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(callbacks))

    y: list = []
    y_replay: list = []
    fmu.time = t0
    try:
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
    except Exception as e:  # fmi2Instantiate returned NULL: nothing to release
        failure = {"call": "fmi2Instantiate", "status": "NULL", "time": t0, "step": None,
                   "error": f"{type(e).__name__}: {e}"}
        instantiated = False
    else:
        instantiated = True
        if "script" in job:
            failure = run_script(fmu, job, vars_, log)
        else:
            failure = run_job(fmu, job, vars_, in_vr, out_vr, y, y_replay, log)
    # release as FMI 2.0 allows after the worst status seen (a careless host: always)
    fmu.time, fmu.step = None, None
    careless = bool(job.get("keep_going"))
    if instantiated and (fmu.worst < FATAL or careless):
        if (fmu.worst < ERROR or careless) and not fmu.terminated:
            try:
                fmu.terminate()
            except FMICallException as e:
                log.append(f"driver: {e}")
        fmu.freeInstance()
    elif instantiated:
        log.append("driver: fmi2Fatal: the instance is left alone")
    return {"fmu": fmu, "failure": failure, "y": y, "y_replay": y_replay,
            "outputs": outputs, "instantiated": instantiated, "callbacks": callbacks}


def main(job_path: str, out_path: str) -> int:
    job = json.loads(Path(job_path).read_text())
    md = read_model_description(job["fmu"])
    unzip = extract(job["fmu"])
    log: list = []
    path_before = len(sys.path)
    records = [one_run(dict(job, **r), md, unzip, log) for r in job.get("runs", [{}])]
    sys_path = [path_before, len(sys.path)]
    last = records[-1]
    fmu, failure, y, y_replay, outputs = (last[k] for k in ("fmu", "failure", "y",
                                                            "y_replay", "outputs"))
    instantiated = all(r["instantiated"] for r in records)
    worst = max(r["fmu"].worst for r in records)
    runs = [{"failure": r["failure"], "calls": r["fmu"].calls, "messages": r["fmu"].messages,
             "returns": r["fmu"].returns} for r in records]
    # every bundled package must come from this FMU's resources
    res = (Path(unzip) / "resources").resolve()
    origins = {p: getattr(sys.modules.get(p), "__file__", None) for p in BUNDLED}
    foreign = {p: f for p, f in origins.items() if f and res not in Path(f).resolve().parents}
    ok = all(r["failure"] is None for r in records) and worst <= 1
    np.savez(out_path, y=np.asarray(y, dtype=float), y_replay=np.asarray(y_replay, dtype=float),
             status=0 if ok else 1, failure=json.dumps(failure), calls=json.dumps(fmu.calls),
             counts=json.dumps(dict(fmu.counts)), messages=json.dumps(fmu.messages),
             returns=json.dumps(fmu.returns), runs=json.dumps(runs), sys_path=sys_path,
             log=np.asarray(log, dtype=object), outputs=np.asarray(outputs),
             foreign=json.dumps(foreign))
    if not instantiated or worst < FATAL:
        release_pythonfmu(Path(unzip) / "binaries")
        shutil.rmtree(unzip, ignore_errors=True)
    return 0


def release_pythonfmu(binaries: Path) -> None:
    """Release pythonfmu 0.7.0's interpreter state before exit.

    Its library cannot be unloaded, and at process exit its C++ static destructor
    and its ``finalizePythonInterpreter`` run in the wrong order (a use after free
    that can abort the process: "corrupted double-linked list"). Calling the
    exported function first, while Python still runs, leaves nothing for the late
    call. ``orchestrator.cosim.description.pythonfmu`` does the same from an atexit hook.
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

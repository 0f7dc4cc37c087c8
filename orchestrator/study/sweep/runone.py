"""One run of a study, executed in a worker process (or in-process for ``--workers 1``).

:func:`run_one` flies a :class:`~orchestrator.study.sweep.plan.RunSpec` and returns
its row: the sampled values, every metric of :func:`orchestrator.study.metrics.compute`
(the names of ``quadfmu simulate``'s metrics.json), ``status`` (``ok`` or ``failed``),
``reason`` and the machine-dependent ``wall_s``, ``worker``, ``host``. A
:class:`orchestrator.cosim.master.SimulationError` (an FMU's error, a diverged plant) is a
failed row, not an exception. A lock makes a worker with several threads still fly
one co-simulation at a time. No signal handler is installed here.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import threading
import time

from orchestrator.cosim import master
from orchestrator.cosim.system.model import Assembly
from orchestrator.cosim.system.toml_reader import parse_assembly
from orchestrator.study import metrics as mt
from orchestrator.study.sweep.fmucache import verified_path
from orchestrator.study.sweep.model import METRICS
from orchestrator.study.sweep.plan import RunSpec

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = ["build_assembly", "fly", "metrics_of", "run_one"]

_lock = threading.Lock()
_assemblies: dict = {}
#: Seconds from the task's start to the first step of the last run (bench only).
last_setup_s: list[float] = []


def build_assembly(spec: RunSpec) -> Assembly:
    """The run's assembly, its FMUs taken from this machine's digest-keyed cache.

    Raises
    ------
    orchestrator.study.sweep.fmucache.FMUCacheError
        When a cached FMU is missing or its content does not have its digest.
    """
    key = (spec.assembly_toml, spec.fmus)
    a = _assemblies.get(key)
    if a is None:
        a = parse_assembly(tomllib.loads(spec.assembly_toml))
        # content checked once per process and study (FMUCacheError: not flown)
        paths = {comp: verified_path(digest, name) for comp, name, digest in spec.fmus}
        comps = tuple(dataclasses.replace(c, fmu=paths[c.name]) for c in a.components)
        a = dataclasses.replace(a, components=comps)
        _assemblies.clear()  # one study at a time: keep the cache small
        _assemblies[key] = a
    return a


def fly(spec: RunSpec, stop=None):
    """The run's record (raises :class:`orchestrator.cosim.master.SimulationError`;
    :class:`~orchestrator.cosim.master.Interrupted` when ``stop`` stopped it)."""
    return master.run(build_assembly(spec), params=dict(spec.params) or None, stop=stop)


def metrics_of(rec) -> dict:
    """Every metric of :data:`METRICS` (NaN when the record cannot give it)."""
    m = mt.compute(rec) if len(rec) > 1 else {}
    return {k: float(m[k]) if k in m else math.nan for k in METRICS}


def run_one(spec: RunSpec, stop=None) -> dict:
    """Fly one run and return its row (see the module docstring; ``stop``: the caller's
    stop object when it runs in the caller's process)."""
    t0 = time.perf_counter()
    status, reason, rec = "ok", "", None
    if spec.invalid:  # a sample that is not a finite float: nothing to fly
        status, reason = "failed", spec.invalid
    else:
        with _lock:
            try:
                rec = fly(spec, stop)
            except master.SimulationError as exc:
                status, reason = "failed", " | ".join(str(exc).split("\n"))[:1000] or repr(exc)
    if rec is not None:
        values = metrics_of(rec)
        bad = [k for k in ("rms_ex", "rms_ey", "rms_ez") if not math.isfinite(values[k])]
        if bad:
            status, reason = "failed", f"diverged: {', '.join(bad)} not finite"
    else:
        values = {k: math.nan for k in METRICS}
    row = {"run_id": spec.run_id, "draw": spec.draw, "variant": spec.variant}
    row.update(dict(spec.params))
    row.update(values)
    row.update({"status": status, "reason": reason, "wall_s": time.perf_counter() - t0,
                "worker": f"{socket.gethostname()}:{os.getpid()}",
                "host": socket.gethostname()})
    return row

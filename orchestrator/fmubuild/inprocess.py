"""The same assembly with the same laws, in-process, without FMI.

A reference for the FMU assembly: it reads the same assembly file (connections,
parameters, order), instantiates each FMU's Python slave class directly (no
pythonfmu C layer, no ctypes), and steps them with the master's timing (docs/timing.md).
The record has the master's layout, so the two can be compared value for value:
`tests/loops/test_inprocess.py` checks they are identical, and
`bench/bench_inprocess.py` measures what the FMI boundary costs.

Only FMUs built by this project (``orchestrator.fmubuild.catalogue.FMUS``) can run here.
"""

from __future__ import annotations

import importlib

import numpy as np

from orchestrator.cosim.master import RunOptions, prepare, record_dtype
from orchestrator.cosim.record import shift_interval_columns
from orchestrator.fmubuild.catalogue import FMUS

_CLASSES = {s.name: s for s in FMUS}


def _slave(name: str, model_name: str, params: dict, t0: float):
    spec = _CLASSES.get(model_name)
    if spec is None:
        raise ValueError(f"component {name!r}: {model_name} is not a quadfmu FMU")
    obj = getattr(importlib.import_module(spec.module), model_name)(instance_name=name)
    by_name = {v.name: v for v in obj.vars.values()}
    for k, v in params.items():
        by_name[k].setter(v)
    obj.setup_experiment(t0)
    obj.enter_initialization_mode()
    obj.exit_initialization_mode()
    if obj.law is None:
        raise ValueError(f"component {name!r}: {obj._init_error}")
    return obj


def run_inprocess(assembly, options: RunOptions | None = None) -> np.ndarray:
    """Run an assembly with the slave classes in this process; returns the record.

    Parameters
    ----------
    assembly : Assembly or path
    options : RunOptions, optional
        The master's overrides (params, t_end, dt, ordering, fmu_dir, record).
    """
    checked = prepare(assembly, options or RunOptions())
    names = checked.assembly.component_names
    t0, h, n = checked.t_start, checked.step, checked.n_steps
    objs = {c: _slave(c, checked.infos[c].model_name, dict(checked.parameters[c]), t0)
            for c in names}
    out_pos = {c: {v.name: i for i, v in enumerate(type(objs[c]).OUTPUTS)} for c in names}
    in_pos = {c: {v.name: i for i, v in enumerate(type(objs[c]).INPUTS)} for c in names}
    wires = {c: [(in_pos[c][i], objs[s]._y, out_pos[s][o]) for i, s, o in checked.sources[c]]
             for c in names}
    every = {c: checked.assembly.component(c).every for c in names}
    cols = [(objs[c]._y, out_pos[c][o]) for c, o in checked.columns]
    interval = [1 + j for j, c in enumerate(checked.columns) if checked.is_interval(*c)]

    def transfer(c):
        u = objs[c]._u
        for i, y, j in wires[c]:
            u[i] = y[j]

    for c in names:  # the single transfer after initialisation
        transfer(c)
    rec = np.empty((n + 1, 1 + len(cols)))
    jacobi = checked.ordering == "jacobi"
    for k in range(n + 1):
        rec[k, 1:] = [y[j] for y, j in cols]
        if k == n:
            break
        t = t0 + k * h
        active = [c for c in checked.order if k % every[c] == 0]
        if jacobi:
            for c in active:
                transfer(c)
        for c in active:
            if not jacobi:
                transfer(c)
            if not objs[c].do_step(t, every[c] * h):
                raise RuntimeError(f"component {c!r} failed at t = {t:.6g} s")
    rec[:, 0] = t0 + np.arange(n + 1) * h
    shift_interval_columns(rec, np.array(interval, dtype=np.intp))
    return rec.view(record_dtype(checked)).reshape(n + 1)

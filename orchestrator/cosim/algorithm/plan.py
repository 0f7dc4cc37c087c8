"""Gauss-Seidel and Jacobi as plans: what each component does in each step, prepared
once before the first step and driven by the one step loop (:mod:`.loop`).

A plan holds, per phase k % period (components with ``every = n`` step when k % n == 0):

* ``steps``: the components that step, in the assembly's order, each a :class:`StepCall`:
  set its inputs (when it has any), doStep, and, under Gauss-Seidel, read its outputs
  right after its step (so a component later in the order sees them in this step);
* ``reads``: under Jacobi, the outputs read after every component of the phase has
  stepped (libcosim's convention); empty under Gauss-Seidel;
* ``propagate``: under Gauss-Seidel with direct-feedthrough components, the propagation
  through them after the last step (set inputs, re-read outputs, no step); else None.

The timing these give is stated in docs/cosim.md (The master's contract).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from orchestrator.cosim.algorithm.exchange import Exchange
from orchestrator.cosim.algorithm.ports import Propagation, TypedIO
from orchestrator.cosim.instance import FMUInstance
from orchestrator.cosim.system.checks import CheckedAssembly

__all__ = ["Plan", "ReadCall", "StepCall", "gauss_seidel", "jacobi", "make_plan"]


class StepCall(NamedTuple):
    """One component's calls in one step (unpacked as a tuple in the hot loop).

    ``sets``: whether inputs are set (Real inputs, or typed ones: then ``set_real`` also
    sets those); ``n_in``: the number of Real inputs. ``gets`` and ``n_out`` likewise for
    the read after the step (``gets`` False under Jacobi: :class:`ReadCall` does it).
    """

    comp: int
    sets: bool
    in_vr: object
    n_in: int
    in_arr: object
    in_idx: np.ndarray
    in_view: np.ndarray
    set_real: object
    do_step: object
    step: float
    gets: bool
    get_real: object
    out_vr: object
    n_out: int
    out_arr: object
    index: int


class ReadCall(NamedTuple):
    """One component's output read after a Jacobi step."""

    comp: int
    get_real: object
    out_vr: object
    n_out: int
    out_arr: object
    index: int


class Plan(NamedTuple):
    """What the step loop runs (see the module docstring)."""

    ordering: str
    period: int
    steps: tuple[tuple[StepCall, ...], ...]
    reads: tuple[tuple[ReadCall, ...], ...]
    propagate: Propagation | None


def _step_calls(checked: CheckedAssembly, exchange: Exchange,
                instances: Mapping[str, FMUInstance]) -> list[StepCall]:
    every = {c.name: c.every for c in checked.assembly.components}
    calls = []
    for i, name in enumerate(checked.order):
        inst = instances[name]
        hot = inst.hot_calls()
        set_real, get_real = hot.set_real, hot.get_real
        sets, gets = hot.n_in > 0, hot.n_out > 0
        typed = TypedIO.make(inst, exchange, checked)
        if typed is not None and typed.has_inputs:
            sets, set_real = True, typed.wrap_set(set_real)
        if typed is not None and typed.has_outputs:
            gets, get_real = True, typed.wrap_get(get_real)
        calls.append(StepCall(
            hot.component, sets, hot.in_vr, hot.n_in, hot.in_array, exchange.in_index[name],
            hot.in_values, set_real, hot.do_step, every[name] * checked.step, gets, get_real,
            hot.out_vr, hot.n_out, hot.out_array, i,
        ))
    return calls


def _phases(checked: CheckedAssembly, calls: list[StepCall]):
    every = {c.name: c.every for c in checked.assembly.components}
    period = math.lcm(*every.values())
    phases = tuple(
        tuple(c for c in calls if phase % every[checked.order[c.index]] == 0)
        for phase in range(period)
    )
    return period, phases


def gauss_seidel(checked: CheckedAssembly, exchange: Exchange,
                 instances: Mapping[str, FMUInstance]) -> Plan:
    """Each component reads its outputs right after its step; the feedthrough
    propagation follows the last step."""
    period, steps = _phases(checked, _step_calls(checked, exchange, instances))
    propagate = None
    if checked.step_propagation:
        propagate = Propagation(checked.step_propagation, instances, exchange, checked)
    return Plan("gauss-seidel", period, steps, tuple(() for _ in steps), propagate)


def jacobi(checked: CheckedAssembly, exchange: Exchange,
           instances: Mapping[str, FMUInstance]) -> Plan:
    """All components of the phase step on the values of the last exchange, then all
    their outputs are read (no re-read through feedthrough)."""
    period, phases = _phases(checked, _step_calls(checked, exchange, instances))
    steps = tuple(tuple(c._replace(gets=False) for c in phase) for phase in phases)
    reads = tuple(
        tuple(ReadCall(c.comp, c.get_real, c.out_vr, c.n_out, c.out_arr, c.index)
              for c in phase if c.gets)
        for phase in phases
    )
    return Plan("jacobi", period, steps, reads, None)


def make_plan(checked: CheckedAssembly, exchange: Exchange,
              instances: Mapping[str, FMUInstance]) -> Plan:
    """The plan of the assembly's ordering."""
    build = jacobi if checked.ordering == "jacobi" else gauss_seidel
    return build(checked, exchange, instances)

"""Typed inputs and outputs of a component in a step, and the propagation through the
direct-feedthrough components (set inputs, re-read outputs, no step)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from orchestrator.cosim.algorithm.exchange import Exchange
from orchestrator.cosim.instance import FMUInstance
from orchestrator.cosim.status import Status
from orchestrator.cosim.system.checks import CheckedAssembly
from orchestrator.cosim.system.graph import PortOp

__all__ = ["Propagation", "TypedIO"]

WARNING = Status.WARNING


class TypedIO:
    """A component's connected typed inputs and read typed outputs (slow path)."""

    __slots__ = ("_in", "_in_src", "_out", "_out_dst", "_values")

    def __init__(self, inst: FMUInstance, exchange: Exchange, checked: CheckedAssembly):
        name = inst.name
        ins = [(i, s, o) for i, s, o in checked.sources[name]
               if checked.type_of(name, i) != "Real"]
        outs = exchange.typed_outputs[name]
        self._values = exchange.typed_values
        self._in = inst.typed_ports([i for i, _, _ in ins]) if ins else None
        self._in_src = [exchange.typed_index[(s, o)] for _, s, o in ins]
        self._out = inst.typed_ports(outs) if outs else None
        self._out_dst = [exchange.typed_index[(name, o)] for o in outs]

    @property
    def has_inputs(self) -> bool:
        """Whether the component has connected typed inputs."""
        return self._in is not None

    @property
    def has_outputs(self) -> bool:
        """Whether the component has typed outputs that are read."""
        return self._out is not None

    @classmethod
    def make(cls, inst: FMUInstance, exchange: Exchange,
             checked: CheckedAssembly) -> TypedIO | None:
        """None for a component that exchanges and records Real values only."""
        io = cls(inst, exchange, checked)
        return io if io._in is not None or io._out is not None else None

    def wrap_set(self, set_real):
        """``fmi2SetReal`` (when there are Real inputs) followed by the typed sets, with
        fmi2SetReal's signature: in the step loop a component with typed inputs costs no
        test of its own."""

        def set_all(component, vr, n_real, array):
            status = set_real(component, vr, n_real, array) if n_real else 0
            if status > WARNING:
                return status
            self.set(None)
            return status

        return set_all

    def wrap_get(self, get_real):
        """``fmi2GetReal`` followed by the typed gets (see :meth:`wrap_set`)."""

        def get_all(component, vr, n_real, array):
            status = get_real(component, vr, n_real, array) if n_real else 0
            if status > WARNING:
                return status
            self.get(None)
            return status

        return get_all

    def set(self, time: float | None) -> None:
        """Set the typed inputs from the current values of their sources."""
        if self._in is not None:
            values = self._values
            self._in.set([values[j] for j in self._in_src], time)

    def get(self, time: float | None) -> None:
        """Read the typed outputs into the shared list."""
        if self._out is not None:
            values = self._values
            for j, value in zip(self._out_dst, self._out.get(time), strict=True):
                values[j] = value


class Propagation:
    """Set inputs and re-read outputs in dependency order, without stepping."""

    def __init__(self, ops: Sequence[PortOp], instances: Mapping[str, FMUInstance],
                 exchange: Exchange, checked: CheckedAssembly):
        self.values, self.typed_values = exchange.values, exchange.typed_values
        self.calls = [self._compile(op, instances[op.component], exchange, checked)
                      for op in ops]

    @staticmethod
    def _compile(op: PortOp, inst: FMUInstance, exchange: Exchange,
                 checked: CheckedAssembly):
        name = op.component
        real = [n for n in op.names if checked.type_of(name, n) == "Real"]
        typed = [n for n in op.names if checked.type_of(name, n) != "Real"]
        sources = {i: (s, o) for i, s, o in checked.sources[name]}
        if op.kind == "set":
            idx = np.array([exchange.index[sources[i]] for i in real], dtype=np.intp)
            typed_idx = [exchange.typed_index[sources[i]] for i in typed]
        else:
            idx = np.array([exchange.index[(name, o)] for o in real], dtype=np.intp)
            typed_idx = [exchange.typed_index[(name, o)] for o in typed]
        vr = (fmi2ValueReference * max(len(real), 1))(
            *[checked.infos[name].variables[n].value_reference for n in real])
        array = (fmi2Real * max(len(real), 1))()
        ports = inst.typed_ports(typed) if typed else None
        view = np.ctypeslib.as_array(array)[:len(real)]
        calls = inst.hot_calls()
        call = calls.set_real if op.kind == "set" else calls.get_real
        return (op.kind, inst.check, calls.component, call, len(real), vr, array, view, idx,
                ports, typed_idx)

    def __call__(self, time: float) -> None:
        values, typed_values = self.values, self.typed_values
        for kind, check, comp, call, n, vr, array, view, idx, ports, typed_idx in self.calls:
            if kind == "set":
                if n:
                    values.take(idx, None, view, "clip")
                    check("fmi2SetReal", call(comp, vr, n, array), time)
                if ports is not None:
                    ports.set([typed_values[j] for j in typed_idx], time)
            else:
                if n:
                    check("fmi2GetReal", call(comp, vr, n, array), time)
                    values[idx] = view
                if ports is not None:
                    for j, value in zip(typed_idx, ports.get(time), strict=True):
                        typed_values[j] = value

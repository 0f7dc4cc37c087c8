"""The start of a run (as libcosim): setup, start values, initialisation mode, read every
output and propagate, exit, read and propagate again (docs/cosim.md, The master's
contract)."""

from __future__ import annotations

from collections.abc import Mapping

from orchestrator.cosim.algorithm.exchange import Exchange
from orchestrator.cosim.algorithm.loop import Cursor
from orchestrator.cosim.algorithm.ports import Propagation, TypedIO
from orchestrator.cosim.instance import FMUInstance
from orchestrator.cosim.system.checks import CheckedAssembly

__all__ = ["initialise"]


def _read_all(checked: CheckedAssembly, exchange: Exchange,
              instances: Mapping[str, FMUInstance], cursor: Cursor, time: float) -> None:
    for name in checked.order:
        cursor.at(name, "get")
        inst = instances[name]
        inst.get_outputs(time)
        typed = TypedIO.make(inst, exchange, checked)
        if typed is not None:
            typed.get(time)


def initialise(checked: CheckedAssembly, exchange: Exchange,
               instances: Mapping[str, FMUInstance], cursor: Cursor) -> None:
    """Start values, initialisation mode, propagation, exit, read and propagate again."""
    t0 = checked.t_start
    propagate = Propagation(checked.init_propagation, instances, exchange, checked)
    for phase in ("setup", "parameters", "enter"):
        for name in checked.order:
            cursor.at(name, phase)
            inst = instances[name]
            if phase == "setup":
                inst.setup_experiment(t0, checked.t_end)
            elif phase == "parameters":
                inst.set_parameters(checked.parameters[name])
            else:
                inst.enter_initialization_mode()
    _read_all(checked, exchange, instances, cursor, t0)
    cursor.at(None, "propagation")
    propagate(t0)
    for name in checked.order:
        cursor.at(name, "exit")
        instances[name].exit_initialization_mode()
    _read_all(checked, exchange, instances, cursor, t0)
    cursor.at(None, "propagation")
    propagate(t0)

"""Former home of the feedthrough graph: a thin re-export of
:mod:`orchestrator.cosim.system.graph` (issue 19), kept while other modules move. No
private name was imported from here by another module."""

from orchestrator.cosim.system.graph import PortOp, find_loop, format_loop, propagation

__all__ = ["PortOp", "find_loop", "format_loop", "propagation"]

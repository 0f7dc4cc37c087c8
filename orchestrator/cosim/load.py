"""Former home of :func:`load_assembly`: a thin re-export of
:mod:`orchestrator.cosim.system.load` (issue 19), kept while other modules move. No
private name was imported from here by another module."""

from orchestrator.cosim.system.load import load_assembly

__all__ = ["load_assembly"]

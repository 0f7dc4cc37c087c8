"""Moved to :mod:`orchestrator.cosim.description.archive` (this shim goes at the end of
issue 19)."""

from orchestrator.cosim.description.archive import *  # noqa: F403
from orchestrator.cosim.description.archive import Limit, __all__, limits, parse, unsafe_name  # noqa: F401

"""Former home of the assembly model, its TOML reader, its checks and its writer: a thin
re-export of :mod:`orchestrator.cosim.system` (issue 19), kept while other modules move.

Import from the new modules: :mod:`~orchestrator.cosim.system.model`,
:mod:`~orchestrator.cosim.system.toml_reader`, :mod:`~orchestrator.cosim.system.checks`,
:mod:`~orchestrator.cosim.system.toml_writer`, :mod:`~orchestrator.cosim.system.lookup`,
:mod:`~orchestrator.cosim.system.load`. No private name was imported from here by another
module; the description names (``FMUFormatError`` ...) were re-exported and stay so.
"""

from orchestrator.cosim.description.model import FMUFormatError, FMUInfo, fmu_info
from orchestrator.cosim.instance import coerce_value
from orchestrator.cosim.system.checks import CheckedAssembly, check_assembly, is_glob, time_grid
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.lookup import fmu_build, fmu_places, locate_fmu
from orchestrator.cosim.system.model import (
    ORDERINGS,
    Assembly,
    Component,
    Connection,
    Experiment,
    Link,
    ParamValue,
)
from orchestrator.cosim.system.start_values import START_RULE
from orchestrator.cosim.system.toml_reader import parse_assembly, read_toml
from orchestrator.cosim.system.toml_writer import dumps_assembly, write_assembly

#: The TOML reader under its former name (TOML files only; prefer
#: :func:`orchestrator.cosim.system.load.load_assembly`, which also reads SSP archives).
load_assembly = read_toml

__all__ = [
    "FMUFormatError",
    "FMUInfo",
    "ORDERINGS",
    "Assembly",
    "AssemblyError",
    "CheckedAssembly",
    "Component",
    "Connection",
    "Experiment",
    "Link",
    "ParamValue",
    "START_RULE",
    "check_assembly",
    "coerce_value",
    "dumps_assembly",
    "fmu_build",
    "fmu_info",
    "fmu_places",
    "is_glob",
    "load_assembly",
    "locate_fmu",
    "parse_assembly",
    "read_toml",
    "time_grid",
    "write_assembly",
]

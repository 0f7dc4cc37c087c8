"""What an FMU file is, read without running it.

- :mod:`.model`: the model description (:class:`FMUInfo`, :class:`Variable`,
  :class:`DefaultExperiment`, :func:`fmu_info`, the quadfmu timing annotation, the
  output dependencies, the value-reference and platform checks).
- :mod:`.archive`: zip archives (FMUs, SSPs) read and unpacked within limits.
- :mod:`.extraction`: FMUs extracted once per process, removed at exit.
- :mod:`.pythonfmu`: the workarounds for pythonfmu 0.7.0's wrapper (resource paths,
  ``sys.path``, the state released at exit).
"""

from orchestrator.cosim.description.extraction import (
    extract_fmu,
    extraction_root,
    remove_extracted,
)
from orchestrator.cosim.description.model import (
    DefaultExperiment,
    FMUFormatError,
    FMUInfo,
    Variable,
    check_runnable,
    fmu_info,
    read_dependencies,
    read_interval_outputs,
)
from orchestrator.cosim.description.pythonfmu import resource_location, uri_safe

__all__ = ["DefaultExperiment", "FMUFormatError", "FMUInfo", "Variable", "check_runnable",
           "extract_fmu", "extraction_root", "fmu_info", "read_dependencies",
           "read_interval_outputs", "remove_extracted", "resource_location", "uri_safe"]

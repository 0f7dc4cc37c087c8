"""Moved: :mod:`orchestrator.cosim.description` (model description, extraction, pythonfmu's
workarounds), :mod:`orchestrator.cosim.instance` (the live instance),
:mod:`orchestrator.cosim.status` and :mod:`orchestrator.cosim.registry`. This shim goes at
the end of issue 19."""

from orchestrator.cosim.description.extraction import (  # noqa: F401
    extract_fmu,
    extraction_root,
    remove_extracted,
)
from orchestrator.cosim.description.model import (  # noqa: F401
    MODEL_DESCRIPTION,
    VENDOR_TOOL,
    DefaultExperiment,
    FMUFormatError,
    FMUInfo,
    Variable,
    check_runnable,
    file_key,
    fmu_info,
    read_dependencies,
    read_interval_outputs,
)
from orchestrator.cosim.description.pythonfmu import resource_location, uri_safe  # noqa: F401
from orchestrator.cosim.instance import (  # noqa: F401
    FMUError,
    FMUInstance,
    StatusWarning,
    TypedPorts,
    coerce_value,
    format_failure,
)
from orchestrator.cosim.registry import LOG_SEQ  # noqa: F401
from orchestrator.cosim.status import STATUS_NAMES, LogMessage, status_name  # noqa: F401

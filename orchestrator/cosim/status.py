"""The fmi2Status codes under one name each, and the messages an FMU logs with them."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = ["STATUS_NAMES", "LogMessage", "Status", "status_name"]


class Status(IntEnum):
    """``fmi2Status`` (FMI 2.0): what every FMI call returns."""

    OK = 0
    WARNING = 1  # the computation goes on
    DISCARD = 2  # doStep: the step was not done (the FMU may have ended the simulation)
    ERROR = 3  # FMI 2.0 allows only fmi2FreeInstance (or fmi2Reset) after it
    FATAL = 4  # FMI 2.0 allows no further call at all
    PENDING = 5  # asynchronous doStep (not used by this master)


#: Names of the fmi2Status codes as messages print them, indexed by the code.
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

#: ``fmi2StatusKind`` fmi2Terminated (the argument of fmi2GetBooleanStatus).
TERMINATED_KIND = 3


def status_name(status: int) -> str:
    """Return the name of an fmi2Status code (``"status 7"`` for unknown codes)."""
    if 0 <= status < len(STATUS_NAMES):
        return STATUS_NAMES[status]
    return f"status {status}"


@dataclass(frozen=True)
class LogMessage:
    """One message logged by an FMU through the fmi2CallbackLogger."""

    status: int
    category: str
    message: str
    seq: int = 0  # the process-wide order in which messages arrived (registry.LOG_SEQ)

    def __str__(self) -> str:
        return f"[{status_name(self.status)}] {self.message}"

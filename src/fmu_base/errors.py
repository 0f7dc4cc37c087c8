"""The errors a law raises (imports nothing: a law never imports pythonfmu).

:mod:`fmu_base.slave` re-exports :class:`StepError` and turns it into an FMI error
(docs/fmu-host-contract.md).
"""

from __future__ import annotations

__all__ = ["StepError"]


class StepError(Exception):
    """A law's step failed for a reason the FMU reports as an FMI error."""

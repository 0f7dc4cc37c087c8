"""A worker plugin that removes the FMUs a Dask worker extracted when it closes.

A worker removes its extracted FMU folders at exit
(:func:`orchestrator.cosim.description.extraction.extract_fmu`), but a worker busy with a
flight when its cluster shuts down (a study interrupted by Ctrl-C or SIGTERM) is
terminated by its nanny once the close times out, and a terminated process runs no exit
handler. The plugin's ``teardown`` runs early in the worker's close, before that wait: the
folders go first (a flight still running keeps what it has loaded; Linux keeps a removed
file's mapping), whatever ends the process."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["RemoveExtracted"]


class RemoveExtracted(WorkerPlugin):
    """On a worker's close: remove the FMU folders that worker process extracted."""

    name = "quadfmu-remove-extracted"

    def teardown(self, worker=None) -> None:
        from orchestrator.cosim.description.extraction import remove_extracted

        remove_extracted()

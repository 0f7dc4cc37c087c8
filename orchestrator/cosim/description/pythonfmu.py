"""Workarounds for pythonfmu 0.7.0's wrapper, kept apart from the FMI code they serve.

* Resource locations: the wrapper strips ``file://`` and decodes only ``%20``, so a
  folder whose URI holds any other escape is looked for under a wrong name and the FMU
  crashes the host in ``fmi2Instantiate`` (docs/tools.md, pythonfmu and percent-encoded
  paths): FMUs are extracted only under a :func:`uri_safe` folder and a pythonfmu FMU gets
  its path unescaped (:func:`resource_location`).
* ``sys.path``: the wrapper adds its resources folder at every instantiation
  (:func:`dedupe_sys_path`).
* Exit: a pythonfmu library still loaded at exit (the first one loaded always is) runs
  its C++ static destructor of ``pyState`` before its ``__attribute__((destructor))``
  ``finalizePythonInterpreter``, which then resets the destroyed pointer: a use after
  free (valgrind) that aborted test processes at exit ("corrupted double-linked list").
  Calling the exported ``finalizePythonInterpreter`` ourselves from a Python atexit
  handler, which runs before those, releases the state in order and leaves nothing for
  the late call (:func:`release_pythonfmu_states`). With the host's Python still running,
  that state only holds a finished thread, and a later instance would make a new one.

The double release after fmi2Fatal is avoided where instances are released
(:meth:`orchestrator.cosim.instance.FMUInstance.close`).
"""

from __future__ import annotations

import atexit
import ctypes
import os
import sys
import urllib.parse
from pathlib import Path

from orchestrator.cosim.registry import PYTHONFMU_LIBRARIES

__all__ = ["dedupe_sys_path", "release_pythonfmu_states", "remember_library",
           "resource_location", "uri_safe"]


def uri_safe(path: str | os.PathLike) -> bool:
    """Whether ``Path(path).as_uri()`` leaves the path as it is (no percent-encoding).

    pythonfmu 0.7.0's wrapper strips ``file://`` from the resource location and decodes
    only ``%20``: a folder whose URI holds any other escape (a non-ASCII character, a
    ``%``) is looked for under a wrong name and the FMU crashes the host in
    ``fmi2Instantiate`` (docs/tools.md, pythonfmu and percent-encoded paths).
    """
    text = Path(path).as_posix()
    return urllib.parse.quote(text, safe="/:") == text


def resource_location(folder: Path, pythonfmu: bool) -> str:
    """The ``fmi2Instantiate`` resource location of an extracted FMU.

    A file URI (``Path.as_uri()``) in general; for a pythonfmu FMU ``file://`` and the
    path unescaped, which is what its wrapper reads (it strips ``file://`` and decodes only
    ``%20``). Under :func:`~orchestrator.cosim.description.extraction.extraction_root`
    both are the same string.
    """
    resources = folder / "resources"
    if pythonfmu:
        return "file://" + resources.as_posix()
    return resources.as_uri()


def dedupe_sys_path(before: int) -> None:
    """Drop the entries the last instantiation added to ``sys.path`` that were there
    already (pythonfmu 0.7.0 adds its resources folder at every instantiation)."""
    if len(sys.path) <= before:
        return
    seen: set[str] = set()
    kept = []
    for entry in sys.path:
        if entry in seen:
            continue
        seen.add(entry)
        kept.append(entry)
    if len(kept) != len(sys.path):
        sys.path[:] = kept


def remember_library(path: str) -> None:
    """Note a loaded FMU library, so that :func:`release_pythonfmu_states` runs at exit
    (registered at the first library, i.e. after the removal of the extracted folders,
    so it runs before that removal)."""
    if not PYTHONFMU_LIBRARIES:
        atexit.register(release_pythonfmu_states)
    PYTHONFMU_LIBRARIES[path] = None


def release_pythonfmu_states() -> None:
    """Call ``finalizePythonInterpreter`` of every library noted that is still loaded
    (harmless mid-process: a later instance makes a new state)."""
    for path in PYTHONFMU_LIBRARIES:
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)  # only if loaded
            finalize = lib.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        finalize.argtypes = []
        finalize.restype = None
        try:
            finalize()
        except Exception:
            pass

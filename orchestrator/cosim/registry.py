"""The process-wide registries of the co-simulation core, and why each must be one.

Everything else belongs to an object (an instance, a run, a stop flag). What is here is
shared by every run of the process because the thing it stands for is itself
process-wide: a C library loaded once, a folder on disk, a callback that C code holds.

* :data:`LOG_SINKS`, :data:`LOG_IDS`, :data:`LOG_SEQ`, :data:`DISPATCH_LOG`: the ctypes
  log trampoline. fmpy's ``addLoggerProxy`` formats an FMU's variadic message in C and
  forwards it to ONE Python function per process (the last one registered), passing the
  ``componentEnvironment`` through. So every instance registers the same trampoline
  with a unique environment number, and the trampoline routes each message to that
  instance's queue. ``LOG_SEQ[0]`` counts the messages that arrived in the process: a
  mark taken before a call tells which messages that call logged (the step loop takes
  one per step; a list, so the loop reads it without a global look-up).
* :data:`ABANDONED`: the callback structures of instances left after fmi2Fatal (never
  freed, FMI 2.0): the FMU keeps a pointer to them, so they must outlive every run.
* :data:`INFO_CACHE` (under :data:`CACHE_LOCK`): model descriptions by (path, size,
  mtime); a file read once serves every run, thread and study of the process.
* :data:`EXTRACTED`, :data:`EXTRACTED_BY`, :data:`EXTRACTION_ROOTS`: FMUs are extracted
  once per process and file version (a loaded library cannot be unpacked again under
  the instances that use it); the folders are removed at exit by the process that made
  them (a forked child inherits the table but leaves its parent's folders alone).
* :data:`PYTHONFMU_LIBRARIES`: the pythonfmu libraries loaded by this process, whose
  interpreter state is released in order at exit
  (:func:`orchestrator.cosim.description.pythonfmu.release_pythonfmu_states`).
"""

from __future__ import annotations

import itertools
import threading
from collections import deque
from pathlib import Path

from fmpy.fmi2 import fmi2CallbackLoggerTYPE

from orchestrator.cosim.status import LogMessage

__all__ = ["ABANDONED", "CACHE_LOCK", "DISPATCH_LOG", "EXTRACTED", "EXTRACTED_BY",
           "EXTRACTION_ROOTS", "INFO_CACHE", "LOG_IDS", "LOG_SEQ", "LOG_SINKS",
           "PYTHONFMU_LIBRARIES"]

#: Environment number (``componentEnvironment``) to the message queue of its instance.
LOG_SINKS: dict[int, deque] = {}
#: Source of the environment numbers.
LOG_IDS = itertools.count(1)
#: How many FMU messages have arrived in this process (``LOG_SEQ[0]``).
LOG_SEQ = [0]
#: Callback structures of instances abandoned after fmi2Fatal.
ABANDONED: list = []
#: (absolute path, size, mtime_ns) to the FMU's :class:`FMUInfo`.
INFO_CACHE: dict = {}
#: Guards :data:`INFO_CACHE` and :data:`EXTRACTED` (studies run flights in threads).
CACHE_LOCK = threading.Lock()
#: (absolute path, size, mtime_ns) to the folder the FMU is extracted in.
EXTRACTED: dict[tuple[str, int, int], Path] = {}
#: Extracted folder to the id of the process that made it.
EXTRACTED_BY: dict[Path, int] = {}
#: The temporary folder (``tempfile.gettempdir()``) to the extraction root chosen for it.
EXTRACTION_ROOTS: dict[str, Path] = {}
#: Paths of the pythonfmu libraries loaded (a dict: ordered, no duplicates).
PYTHONFMU_LIBRARIES: dict[str, None] = {}


def _dispatch_log(env, _instance, status, category, message) -> None:
    try:
        sink = LOG_SINKS.get(int(env or 0))
        if sink is None:
            return
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        LOG_SEQ[0] += 1
        sink.append(LogMessage(int(status), cat, text, LOG_SEQ[0]))
    except Exception:  # never let an exception cross the C boundary
        pass


#: The one logger callback every instance passes to fmi2Instantiate.
DISPATCH_LOG = fmi2CallbackLoggerTYPE(_dispatch_log)

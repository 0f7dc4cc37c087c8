"""One FMI 2.0 co-simulation FMU: its description and one live instance.

Two layers:

* :func:`fmu_info` reads an FMU's ``modelDescription.xml`` (with fmpy, from the zip, no
  extraction) and the quadfmu vendor annotation (with :mod:`xml.etree`), cached per
  process by (path, size, mtime). The annotation names the outputs that describe the
  interval [t_k, t_{k+1}) rather than the instant t_{k+1} (docs/timing.md, Interval and instant
  outputs)::

      <VendorAnnotations>
        <Tool name="quadfmu"><Timing interval="w1 w2 w3 w4 T_act saturated"/></Tool>
      </VendorAnnotations>

  No annotation means no interval outputs.
* :class:`FMUInstance` is one instance, used as a context manager: it extracts the FMU
  once per process (:func:`extract_fmu`), instantiates it with a logger callback that
  collects the FMU's own messages (so errors can quote its reason), preallocates ctypes
  ``fmi2Real`` arrays and value references for the inputs and outputs it exchanges,
  exposes numpy views on those arrays and the raw dll functions (``fmi2SetReal``,
  ``fmi2GetReal``, ``fmi2DoStep``: fmpy sets their argtypes; fmpy's own wrappers build
  ctypes arrays on every call), and releases the instance on every exit path, errors
  included (docs/tools.md, Instance release): terminate and free; after fmi2Error free only; after
  fmi2Fatal no
  call at all (FMI 2.0; with pythonfmu 0.7.0 a free after Fatal releases Python objects a
  second time). The library handle is always released.

Two defects of pythonfmu 0.7.0 that abort or crash a host process are worked around here
(details at :meth:`FMUInstance.close` and ``_release_pythonfmu_states``): the double
release after Fatal, and a use after free in the library's exit-time destructor when a
pythonfmu library is still loaded at exit (the first one loaded always is).
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import logging
import math
import os
import shutil
import sys
import tempfile
import threading
import urllib.parse
import zipfile
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from xml.etree import ElementTree

import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)
from fmpy.model_description import read_model_description

from orchestrator.cosim.archive import (
    ArchiveError,
    check_archive,
    check_xml,
    read_member,
    unpack,
)

__all__ = [
    "STATUS_NAMES",
    "DefaultExperiment",
    "FMUError",
    "FMUFormatError",
    "FMUInfo",
    "FMUInstance",
    "LOG_SEQ",
    "LogMessage",
    "StatusWarning",
    "TypedPorts",
    "Variable",
    "check_runnable",
    "coerce_value",
    "extract_fmu",
    "extraction_root",
    "fmu_info",
    "read_dependencies",
    "read_interval_outputs",
]

#: Names of the fmi2Status codes, indexed by the code.
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

#: Name of the quadfmu tool in ``<VendorAnnotations>``.
VENDOR_TOOL = "quadfmu"

_WARNING = 1  # fmi2Warning: the computation goes on
_ERROR = 3  # fmi2Error: FMI 2.0 allows only fmi2FreeInstance (or fmi2Reset) after it
_FATAL = 4  # fmi2Fatal: FMI 2.0 allows no further call at all
_TERMINATED = 3  # fmi2StatusKind fmi2Terminated

_logger = logging.getLogger("orchestrator.cosim")

# Instances abandoned after fmi2Fatal (never freed): their callback structures must outlive
# them, since the FMU keeps a pointer to them.
_abandoned: list = []


def status_name(status: int) -> str:
    """Return the name of an fmi2Status code (``"status 7"`` for unknown codes)."""
    if 0 <= status < len(STATUS_NAMES):
        return STATUS_NAMES[status]
    return f"status {status}"


class FMUFormatError(ValueError):
    """An FMU file that is not a usable FMI 2.0 co-simulation FMU."""


class FMUError(RuntimeError):
    """An FMI call that did not return fmi2OK, or an instance that could not be made.

    Parameters
    ----------
    component : str
        Instance (component) name.
    call : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : int or None
        The fmi2Status returned, None when the call raised or returned nothing.
    time : float or None
        Simulation time of the call, when meaningful.
    variable : str or None
        The variable concerned, when known.
    reason : str
        The FMU's logged messages (or the Python error), possibly empty.
    """

    def __init__(
        self,
        component: str,
        call: str,
        status: int | None = None,
        time: float | None = None,
        variable: str | None = None,
        reason: str = "",
    ):
        self.component = component
        self.call = call
        self.status = status
        self.time = time
        self.variable = variable
        self.reason = reason
        super().__init__(format_failure(component, call, status, time, variable, reason))


def format_failure(
    component: str,
    call: str,
    status: int | None,
    time: float | None,
    variable: str | None,
    reason: str,
) -> str:
    """Build the one-paragraph message of a failed FMI call.

    Returns
    -------
    str
        E.g. ``component 'plant': fmi2DoStep returned Discard at t = 0.3 s: <reason>``.
    """
    parts = [f"component {component!r}: {call}"]
    if variable:
        parts.append(f" (variable {variable!r})")
    parts.append(" failed" if status is None else f" returned {status_name(status)}")
    if time is not None:
        parts.append(f" at t = {time!r} s")
    text = "".join(parts)
    reason = reason.strip()
    return f"{text}: {reason}" if reason else f"{text} (the FMU logged no reason)"


@dataclass(frozen=True)
class Variable:
    """One scalar variable of a model description.

    Attributes
    ----------
    name, type, causality, variability : str
        As in modelDescription.xml (``type`` is Real, Integer, Boolean, String or
        Enumeration; a missing causality is ``"local"``).
    value_reference : int
    initial : str or None
    start : object
        The declared start value (string form as fmpy returns it), or None.
    unit, description : str or None
    min, max : float or None
        The declared range (``min``/``max`` of the variable or of its declared type).
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    initial: str | None = None
    start: object = None
    unit: str | None = None
    description: str | None = None
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class DefaultExperiment:
    """An FMU's ``DefaultExperiment`` (each field None when the FMU gives none).

    Attributes
    ----------
    start, stop, step : float or None
        ``startTime``, ``stopTime`` and ``stepSize``, s.
    """

    start: float | None = None
    stop: float | None = None
    step: float | None = None


@dataclass(frozen=True)
class FMUInfo:
    """What the master needs to know about one FMU file, read without instantiating it.

    Attributes
    ----------
    path : Path
        Absolute path of the ``.fmu``.
    model_name, guid, model_identifier : str
    description : str or None
    variables : Mapping[str, Variable]
        All variables, by name, in declaration order.
    interval_outputs : frozenset[str]
        Outputs listed in the quadfmu ``Timing`` annotation: after doStep(t_k) they
        describe [t_k, t_{k+1}); every other output is a value at t_{k+1}.
    binaries : Mapping[str, tuple[str, ...]]
        Platform (``linux64``, ``win64`` ...) to the file names under
        ``binaries/<platform>/`` (:func:`check_runnable`).
    """

    path: Path
    model_name: str
    guid: str
    model_identifier: str
    description: str | None
    variables: Mapping[str, Variable]
    interval_outputs: frozenset[str] = field(default_factory=frozenset)
    dependencies: Mapping[str, tuple[str, ...] | None] = field(
        default_factory=lambda: MappingProxyType({})
    )
    default_experiment: DefaultExperiment | None = None
    generation_tool: str | None = None
    binaries: Mapping[str, tuple[str, ...]] = field(
        default_factory=lambda: MappingProxyType({})
    )

    @property
    def is_pythonfmu(self) -> bool:
        """Whether pythonfmu generated the FMU (its wrapper reads resource locations raw)."""
        return (self.generation_tool or "").lower().startswith("pythonfmu")

    def feedthrough(self, output: str) -> tuple[str, ...]:
        """The inputs on which an output depends directly, in declaration order.

        ``ModelStructure/Outputs`` decides: the inputs among an output's
        ``dependencies``; without that attribute (or without the output listed), every
        input, as FMI 2.0 defines the default.
        """
        declared = self.dependencies.get(output)
        if declared is None:
            return self.inputs
        return tuple(n for n in self.inputs if n in declared)

    def names(self, causality: str) -> tuple[str, ...]:
        """Names of the variables of one causality, in declaration order."""
        return tuple(v.name for v in self.variables.values() if v.causality == causality)

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input names, in declaration order."""
        return self.names("input")

    @property
    def outputs(self) -> tuple[str, ...]:
        """Output names, in declaration order."""
        return self.names("output")

    @property
    def parameters(self) -> tuple[str, ...]:
        """Names of the settable parameters (causality ``parameter``), in order."""
        return self.names("parameter")


# ---------------------------------------------------------------------------------------
# Model description and vendor annotation
# ---------------------------------------------------------------------------------------

_info_cache: dict[tuple[str, int, int], FMUInfo] = {}
_cache_lock = threading.Lock()


def _file_key(path: Path) -> tuple[str, int, int]:
    stat = path.stat()
    return (str(path), stat.st_size, stat.st_mtime_ns)


def read_interval_outputs(xml: bytes | str) -> tuple[str, ...]:
    """Return the outputs that the quadfmu ``Timing`` annotation lists as interval outputs.

    Parameters
    ----------
    xml : bytes or str
        The text of a ``modelDescription.xml``.

    Returns
    -------
    tuple of str
        The names in the ``interval`` attribute, in order; empty without an annotation.
    """
    root = ElementTree.fromstring(xml)
    names: list[str] = []
    for tool in root.findall("VendorAnnotations/Tool"):
        if tool.get("name") != VENDOR_TOOL:
            continue
        for timing in tool.findall("Timing"):
            names.extend(timing.get("interval", "").split())
    return tuple(names)


def fmu_info(path: str | os.PathLike) -> FMUInfo:
    """Read an FMU's model description and timing annotation (cached per process).

    Parameters
    ----------
    path : str or PathLike
        The ``.fmu`` file.

    Returns
    -------
    FMUInfo

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FMUFormatError
        If it is not an FMI 2.0 co-simulation FMU, or its annotation names a variable
        that is not one of its outputs.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"FMU file not found: {path}")
    key = _file_key(path)
    with _cache_lock:
        cached = _info_cache.get(key)
    if cached is not None:
        return cached
    info = _read_info(path)
    with _cache_lock:
        _info_cache[key] = info
    return info


#: The FMU's XML document.
MODEL_DESCRIPTION = "modelDescription.xml"


def _read_info(path: Path) -> FMUInfo:
    try:  # the archive's limits and names, then its modelDescription held to its limit
        with zipfile.ZipFile(path) as archive:
            lim = check_archive(archive, path, MODEL_DESCRIPTION, "FMU")
            xml = read_member(archive, path, MODEL_DESCRIPTION, lim)
            platforms = _platforms(archive)
        check_xml(xml, f"{path}: cannot read {MODEL_DESCRIPTION}", "FMI 2.0")
    except ArchiveError as exc:
        raise FMUFormatError(str(exc)) from None
    except KeyError:
        raise FMUFormatError(f"{path}: not a readable FMU (no {MODEL_DESCRIPTION} at the "
                             "top of the archive)") from None
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise FMUFormatError(f"{path}: not a readable FMU ({exc})") from exc
    try:
        md = read_model_description(str(path), validate=False)
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise FMUFormatError(f"{path}: not a readable FMU ({exc})") from exc
    except Exception as exc:  # lxml and fmpy raise assorted exception types
        raise FMUFormatError(f"{path}: cannot read modelDescription.xml ({exc})") from exc
    if md.fmiVersion != "2.0":
        raise FMUFormatError(f"{path}: FMI version {md.fmiVersion}, expected 2.0")
    if md.coSimulation is None:
        raise FMUFormatError(f"{path}: not a co-simulation FMU")
    variables = {}
    for sv in md.modelVariables:
        variables[sv.name] = Variable(
            name=sv.name,
            value_reference=int(sv.valueReference),
            type=sv.type,
            causality=sv.causality or "local",
            variability=sv.variability or "continuous",
            initial=sv.initial,
            start=sv.start,
            unit=sv.unit if sv.unit is not None else getattr(sv.declaredType, "unit", None),
            description=sv.description,
            min=_bound(sv, "min"),
            max=_bound(sv, "max"),
        )
    _check_value_references(path, variables)
    interval = read_interval_outputs(xml)
    outputs = {n for n, v in variables.items() if v.causality == "output"}
    unknown = [n for n in interval if n not in outputs]
    if unknown:
        raise FMUFormatError(
            f"{path}: the quadfmu Timing annotation lists {', '.join(map(repr, unknown))}, "
            "which are not outputs of the FMU"
        )
    typed = [n for n in interval if variables[n].type != "Real"]
    if typed:
        raise FMUFormatError(
            f"{path}: the quadfmu Timing annotation lists {', '.join(map(repr, typed))}, "
            "which are not Real outputs (an interval output is Real: its last row is NaN)"
        )
    return FMUInfo(
        path=path,
        model_name=md.modelName,
        guid=md.guid,
        model_identifier=md.coSimulation.modelIdentifier,
        description=md.description,
        variables=MappingProxyType(variables),
        interval_outputs=frozenset(interval),
        dependencies=MappingProxyType(read_dependencies(xml)),
        default_experiment=_default_experiment(md.defaultExperiment),
        generation_tool=md.generationTool,
        binaries=MappingProxyType(platforms),
    )


def _platforms(archive: zipfile.ZipFile) -> dict[str, tuple[str, ...]]:
    """The shared libraries under ``binaries/<platform>/``, by platform."""
    out: dict[str, list[str]] = {}
    for name in archive.namelist():
        parts = name.split("/")
        if len(parts) == 3 and parts[0] == "binaries" and parts[2]:
            out.setdefault(parts[1], []).append(parts[2])
    return {k: tuple(v) for k, v in out.items()}


def check_runnable(info: FMUInfo) -> None:
    """Refuse, before any run, an FMU that this machine cannot load: no shared library
    ``binaries/<platform>/<modelIdentifier>.<ext>`` for this platform (FMI 2.0).

    Raises
    ------
    FMUFormatError
        Naming the FMU file, this platform, the library looked for and the platforms the
        FMU has binaries for.
    """
    from fmpy import platform, sharedLibraryExtension

    library = f"{info.model_identifier}{sharedLibraryExtension}"
    if library in info.binaries.get(platform, ()):
        return
    others = ", ".join(sorted(p for p in info.binaries if info.binaries[p])) or "none"
    raise FMUFormatError(
        f"{info.path}: no binary for this platform ({platform}): the FMU has no "
        f"binaries/{platform}/{library} (it has binaries for: {others}); it cannot run here")


def _bound(sv, key: str) -> float | None:
    """A variable's ``min`` or ``max`` (its own, else its declared type's), as a float."""
    value = getattr(sv, key, None)
    if value in (None, ""):
        value = getattr(sv.declaredType, key, None) if sv.declaredType is not None else None
    try:
        return None if value in (None, "") else float(value)
    except (TypeError, ValueError):
        return None


_PORTS = ("input", "output", "parameter")


def _check_value_references(path: Path, variables: Mapping[str, Variable]) -> None:
    """Refuse value references shared in a way FMI 2.0's aliases do not allow.

    Variables of one base type may share a value reference only as aliases: at most one
    of them an input, output or parameter, and at most one with a start value. Two ports
    on one value reference would make the master read or set the wrong variable.
    """
    groups: dict[tuple[str, int], list[Variable]] = {}
    for var in variables.values():
        kind = "Integer" if var.type == "Enumeration" else var.type
        groups.setdefault((kind, var.value_reference), []).append(var)
    for (kind, vr), group in groups.items():
        if len(group) < 2:
            continue
        ports = [v for v in group if v.causality in _PORTS]
        starts = [v for v in group if v.start is not None]
        if len(ports) > 1 or len(starts) > 1:
            names = ", ".join(f"{v.name!r} ({v.causality})" for v in group)
            raise FMUFormatError(
                f"{path}: modelDescription.xml gives the {kind} value reference {vr} to "
                f"{names}; variables may share a value reference only as aliases (FMI 2.0: "
                "at most one of them an input, output or parameter, at most one with a "
                "start value)"
            )


def read_dependencies(xml: bytes | str) -> dict[str, tuple[str, ...] | None]:
    """The ``dependencies`` of each output in ``ModelStructure/Outputs``.

    Parameters
    ----------
    xml : bytes or str
        The text of a ``modelDescription.xml``.

    Returns
    -------
    dict
        Output name to the names of the variables it depends on (``()`` for
        ``dependencies=""``), or None where the attribute is absent (FMI 2.0: the output
        then depends on every input). Outputs not listed are absent from the dict.
    """
    root = ElementTree.fromstring(xml)
    names = [sv.get("name", "") for sv in root.findall("ModelVariables/ScalarVariable")]
    out: dict[str, tuple[str, ...] | None] = {}
    for unknown in root.findall("ModelStructure/Outputs/Unknown"):
        index = int(unknown.get("index", "0"))
        if not 1 <= index <= len(names):
            continue
        text = unknown.get("dependencies")
        if text is None:
            out[names[index - 1]] = None
        else:
            out[names[index - 1]] = tuple(
                names[int(i) - 1] for i in text.split() if 1 <= int(i) <= len(names)
            )
    return out


def _default_experiment(element) -> DefaultExperiment | None:
    if element is None:
        return None

    def number(value):
        return None if value in (None, "") else float(value)

    return DefaultExperiment(
        number(element.startTime), number(element.stopTime), number(element.stepSize)
    )


# ---------------------------------------------------------------------------------------
# Extraction (once per process)
# ---------------------------------------------------------------------------------------

_extract_cache: dict[tuple[str, int, int], Path] = {}
_extract_owner: dict[Path, int] = {}
_root_cache: dict[str, Path] = {}


def uri_safe(path: str | os.PathLike) -> bool:
    """Whether ``Path(path).as_uri()`` leaves the path as it is (no percent-encoding).

    pythonfmu 0.7.0's wrapper strips ``file://`` from the resource location and decodes
    only ``%20``: a folder whose URI holds any other escape (a non-ASCII character, a
    ``%``) is looked for under a wrong name and the FMU crashes the host in
    ``fmi2Instantiate`` (docs/tools.md, pythonfmu and percent-encoded paths).
    """
    text = Path(path).as_posix()
    return urllib.parse.quote(text, safe="/:") == text


def extraction_root() -> Path:
    """The folder under which FMUs are extracted: the temporary folder when its path is
    :func:`uri_safe`, else the first safe, writable one of ``/tmp``, ``/var/tmp``,
    ``/dev/shm`` and ``~/.cache``.

    Raises
    ------
    FMUFormatError
        When none of them is safe and writable (naming ``TMPDIR`` and the rule).
    """
    tmp = tempfile.gettempdir()
    cached = _root_cache.get(tmp)
    if cached is not None and cached.is_dir():
        return cached
    candidates = [Path(tmp)]
    if os.name == "posix":
        candidates += [Path("/tmp"), Path("/var/tmp"), Path("/dev/shm")]
    candidates.append(Path.home() / ".cache")
    for folder in candidates:
        if uri_safe(folder) and folder.is_dir() and os.access(folder, os.W_OK | os.X_OK):
            _root_cache[tmp] = folder
            return folder
    raise FMUFormatError(
        f"no folder to extract FMUs into: the temporary folder {tmp!r} (TMPDIR) has a "
        "character that a file URI percent-encodes (not ASCII, '%', a space ...), and "
        "none of /tmp, /var/tmp, /dev/shm, ~/.cache is usable; pythonfmu FMUs need a "
        "resource folder whose path is letters, digits and '_.-/': set TMPDIR to one"
    )


def extract_fmu(path: str | os.PathLike) -> Path:
    """Extract an FMU into a temporary folder, once per process and file version.

    The cache key is (absolute path, size, mtime): a rebuilt file is extracted afresh.
    The folders are removed at exit by the process that made them (a forked child
    inherits the cache but leaves its parent's folders alone).

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    Path
        The folder holding the extracted FMU.
    """
    path = Path(path).resolve()
    key = _file_key(path)
    with _cache_lock:
        folder = _extract_cache.get(key)
        if folder is not None and folder.is_dir():
            return folder
        stem = "".join(c if c.isascii() and (c.isalnum() or c in "_-") else "_"
                       for c in path.stem)
        folder = Path(tempfile.mkdtemp(prefix=f"quadfmu_{stem}_", dir=extraction_root()))
        try:  # within the archive limits, held while unpacking (docs/cosim.md)
            with zipfile.ZipFile(path) as archive:
                unpack(archive, path, folder, MODEL_DESCRIPTION, "FMU")
        except ArchiveError as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise FMUFormatError(str(exc)) from None
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        _extract_cache[key] = folder
        _extract_owner[folder] = os.getpid()
        return folder


@atexit.register
def _remove_extracted() -> None:
    pid = os.getpid()
    for folder, owner in list(_extract_owner.items()):
        if owner == pid:
            shutil.rmtree(folder, ignore_errors=True)


def remove_extracted() -> None:
    """Remove the folders this process extracted (what exit does; for a host that ends
    the process without running exit handlers, e.g. on a second Ctrl-C)."""
    _remove_extracted()


def resource_location(folder: Path, pythonfmu: bool) -> str:
    """The ``fmi2Instantiate`` resource location of an extracted FMU.

    A file URI (``Path.as_uri()``) in general; for a pythonfmu FMU ``file://`` and the
    path unescaped, which is what its wrapper reads (it strips ``file://`` and decodes only
    ``%20``). Under :func:`extraction_root` both are the same string.
    """
    resources = folder / "resources"
    if pythonfmu:
        return "file://" + resources.as_posix()
    return resources.as_uri()


def _dedupe_sys_path(before: int) -> None:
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


# ---------------------------------------------------------------------------------------
# Values
# ---------------------------------------------------------------------------------------


def coerce_value(variable: Variable, value: object) -> float | int | bool | str:
    """Check and convert a value for a variable of the given FMI type.

    Parameters
    ----------
    variable : Variable
    value : object
        A Python bool, int, float or str.

    Returns
    -------
    float, int, bool or str
        ``float`` for Real, ``int`` for Integer and Enumeration, ``bool`` for Boolean,
        ``str`` for String.

    Raises
    ------
    TypeError
        If the value does not fit the type (e.g. 1.5 for an Integer, a bool for a Real).
    """
    kind = variable.type
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise TypeError(f"{variable.name!r} is Real, got {value!r}")
        return float(value)
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise TypeError(f"{variable.name!r} is {kind}, got {value!r}")
        if not (math.isfinite(float(value)) and float(value).is_integer()):
            raise TypeError(f"{variable.name!r} is {kind}, got the non-integer {value!r}")
        result = int(value)
        if not -(2**31) <= result < 2**31:
            raise TypeError(f"{variable.name!r} is {kind}, {value!r} exceeds 32 bits")
        return result
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise TypeError(f"{variable.name!r} is Boolean, got {value!r}")
    if kind == "String":
        if not isinstance(value, str):
            raise TypeError(f"{variable.name!r} is String, got {value!r}")
        return value
    raise TypeError(f"{variable.name!r} has the unsupported type {kind}")


# ---------------------------------------------------------------------------------------
# Instance
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LogMessage:
    """One message logged by an FMU through the fmi2CallbackLogger."""

    status: int
    category: str
    message: str
    seq: int = 0  # the process-wide order in which messages arrived

    def __str__(self) -> str:
        return f"[{status_name(self.status)}] {self.message}"


# pythonfmu libraries that stay loaded until the process exits (the first one loaded
# defines C++ "unique" symbols, which makes the dynamic loader refuse to unload it) hit a
# bug of pythonfmu 0.7.0 at exit: the C++ static destructor of its ``pyState`` pointer runs
# first (an exit handler), then the library's ``__attribute__((destructor))`` calls
# ``finalizePythonInterpreter``, which resets the destroyed pointer: a use after free
# (valgrind) that aborted test processes at exit ("corrupted double-linked list"). Calling
# the exported ``finalizePythonInterpreter`` ourselves from a Python atexit handler (which
# runs before those) releases the state in order and leaves nothing for the late call.
# With the host's Python already running, that state only holds a finished thread, and a
# later instance would make a new one.
_library_paths: dict[str, None] = {}


def _release_pythonfmu_states() -> None:
    for path in _library_paths:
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


atexit.register(_release_pythonfmu_states)  # after _remove_extracted: runs before it


# fmpy's addLoggerProxy formats the variadic message in C and forwards it to ONE Python
# function per process (the last one registered), passing componentEnvironment through.
# So every instance registers the same dispatcher and a unique componentEnvironment, and
# the dispatcher routes each message to its instance's queue.
_log_sinks: dict[int, deque] = {}
_log_ids = itertools.count(1)
#: How many FMU messages have arrived in this process (``LOG_SEQ[0]``): a mark taken
#: before a call tells which messages that call logged.
LOG_SEQ = [0]


def _dispatch_log(env, _instance, status, category, message) -> None:
    try:
        sink = _log_sinks.get(int(env or 0))
        if sink is None:
            return
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        LOG_SEQ[0] += 1
        sink.append(LogMessage(int(status), cat, text, LOG_SEQ[0]))
    except Exception:  # never let an exception cross the C boundary
        pass


_DISPATCH_LOG = fmi2CallbackLoggerTYPE(_dispatch_log)


@dataclass(frozen=True)
class StatusWarning:
    """An fmi2Warning returned by an FMU: the run went on.

    Attributes
    ----------
    component, call : str
    time : float or None
    variable : str or None
    reason : str
        The FMU's latest logged messages.
    """

    component: str
    call: str
    time: float | None
    variable: str | None
    reason: str

    def __str__(self) -> str:
        return format_failure(self.component, self.call, _WARNING, self.time, self.variable,
                              self.reason)


#: FMI type -> (name of the get and set functions' suffix, ctypes element type).
_TYPED_CALLS = {
    "Integer": ("Integer", ctypes.c_int),
    "Enumeration": ("Integer", ctypes.c_int),
    "Boolean": ("Boolean", ctypes.c_int),
    "String": ("String", ctypes.c_char_p),
}


class TypedPorts:
    """Integer, Enumeration, Boolean and String variables of one instance, read or set
    together: one fmi2Get/Set call per FMI type (a slow path beside the Real arrays).

    Values are Python ints (Integer, Enumeration), bools and strs, in the order of
    ``names``.
    """

    __slots__ = ("_groups", "_instance", "names")

    def __init__(self, instance: FMUInstance, names: Sequence[str]):
        self._instance = instance
        self.names = tuple(names)
        groups: dict[str, list[int]] = {}
        for position, name in enumerate(self.names):
            var = instance.info.variables[name]
            if var.type not in _TYPED_CALLS:
                raise ValueError(f"{instance.name}: {name!r} is {var.type}, not a typed port")
            groups.setdefault(_TYPED_CALLS[var.type][0], []).append(position)
        self._groups = []
        for suffix, positions in groups.items():
            ctype = _TYPED_CALLS["String" if suffix == "String" else "Integer"][1]
            vrs = [instance.info.variables[self.names[p]].value_reference for p in positions]
            vr = (fmi2ValueReference * len(vrs))(*vrs)
            self._groups.append((suffix, positions, vr, (ctype * len(vrs))()))

    def get(self, time: float | None = None) -> list:
        """Read the variables; returns their values in the order of :attr:`names`."""
        inst = self._instance
        dll = inst._live().dll
        values: list = [None] * len(self.names)
        for suffix, positions, vr, array in self._groups:
            call = f"fmi2Get{suffix}"
            inst._check(call, getattr(dll, call)(inst.component, vr, len(positions), array),
                        time)
            for j, p in enumerate(positions):
                raw = array[j]
                if suffix == "String":
                    values[p] = (raw or b"").decode("utf-8", "replace")
                elif suffix == "Boolean":
                    values[p] = bool(raw)
                else:
                    values[p] = int(raw)
        return values

    def set(self, values: Sequence, time: float | None = None) -> None:
        """Set the variables to ``values`` (in the order of :attr:`names`)."""
        inst = self._instance
        dll = inst._live().dll
        for suffix, positions, vr, array in self._groups:
            for j, p in enumerate(positions):
                value = values[p]
                array[j] = str(value).encode("utf-8") if suffix == "String" else int(value)
            call = f"fmi2Set{suffix}"
            inst._check(call, getattr(dll, call)(inst.component, vr, len(positions), array),
                        time, self.names[positions[0]] if len(positions) == 1 else None)


class FMUInstance:
    """One instance of a co-simulation FMU, with preallocated exchange arrays.

    Use it as a context manager: ``__enter__`` instantiates (nothing happens before),
    ``__exit__`` releases it on every path (:meth:`close`: terminate and free; after
    fmi2Error only free; after fmi2Fatal nothing, as FMI 2.0 demands).

    Parameters
    ----------
    name : str
        Instance name (the assembly's component name); quoted in errors.
    info : FMUInfo
        From :func:`fmu_info`.
    inputs : sequence of str
        Real inputs that the master sets, in the order of :attr:`in_values`.
    outputs : sequence of str
        Real outputs that the master reads, in the order of :attr:`out_values`.
    output_array : ctypes array of fmi2Real, optional
        Where :meth:`get_outputs` (and the raw ``fmi2GetReal``) write the outputs, e.g.
        a slice of one buffer shared by all instances; by default a fresh array.
    log_limit : int
        How many of the FMU's latest log messages to keep.

    Attributes
    ----------
    in_vr, out_vr : ctypes arrays of fmi2ValueReference
    in_array, out_array : ctypes arrays of fmi2Real
    in_values, out_values : numpy.ndarray
        float64 views on ``in_array`` and ``out_array`` (writing ``in_values`` fills the
        array that :meth:`set_inputs` passes to the FMU).
    n_in, n_out : int
    component : int
        The fmi2Component handle (after instantiation).
    set_real, get_real, do_step_raw : ctypes function pointers
        ``fmi2SetReal``, ``fmi2GetReal`` and ``fmi2DoStep`` of this FMU's library, for
        a hot loop; they return the fmi2Status and raise nothing.
    messages : collections.deque of LogMessage
    """

    def __init__(
        self,
        name: str,
        info: FMUInfo,
        inputs: Sequence[str] = (),
        outputs: Sequence[str] = (),
        output_array: ctypes.Array | None = None,
        log_limit: int = 200,
    ):
        self.name = name
        self.info = info
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        for names, causality in ((self.inputs, "input"), (self.outputs, "output")):
            for var_name in names:
                var = info.variables.get(var_name)
                if var is None or var.causality != causality or var.type != "Real":
                    raise ValueError(f"{name}: {var_name!r} is not a Real {causality}")
        self.n_in = len(self.inputs)
        self.n_out = len(self.outputs)
        self.in_vr = self._vrs(self.inputs)
        self.out_vr = self._vrs(self.outputs)
        self.in_array = (fmi2Real * max(self.n_in, 1))()
        if output_array is None:
            output_array = (fmi2Real * max(self.n_out, 1))()
        elif len(output_array) < self.n_out:
            raise ValueError(f"{name}: output_array holds fewer than {self.n_out} values")
        self.out_array = output_array
        self.in_values = np.ctypeslib.as_array(self.in_array)[: self.n_in]
        self.out_values = np.ctypeslib.as_array(self.out_array)[: self.n_out]
        self.messages: deque[LogMessage] = deque(maxlen=log_limit)
        self.component: int | None = None
        self._slave: FMU2Slave | None = None
        self._callbacks: fmi2CallbackFunctions | None = None
        self._log_id = 0
        self._initialised = False
        self._last_bad_status = 0  # worst of Error (3) and Fatal (4) returned so far
        self.set_real = self.get_real = self.do_step_raw = None
        self.warnings: list[StatusWarning] = []

    def _vrs(self, names: Sequence[str]) -> ctypes.Array:
        vrs = [self.info.variables[n].value_reference for n in names]
        return (fmi2ValueReference * max(len(vrs), 1))(*vrs)

    # -- life cycle ------------------------------------------------------------------

    def __enter__(self) -> FMUInstance:
        try:
            self.instantiate()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def instantiate(self) -> None:
        """Extract (once per process), load the library and call fmi2Instantiate.

        Raises
        ------
        FMUError
            If the library cannot be loaded or fmi2Instantiate returns NULL.
        """
        if self._slave is not None:
            raise RuntimeError(f"{self.name}: already instantiated")
        from fmpy.logging import addLoggerProxy

        try:
            folder = extract_fmu(self.info.path)
            self._slave = FMU2Slave(
                guid=self.info.guid,
                unzipDirectory=str(folder),
                modelIdentifier=self.info.model_identifier,
                instanceName=self.name,
            )
        except Exception as exc:
            raise FMUError(self.name, "load library", reason=str(exc)) from exc
        _library_paths[self._slave.dll._name] = None
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _DISPATCH_LOG
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._log_id = next(_log_ids)
        callbacks.componentEnvironment = self._log_id
        _log_sinks[self._log_id] = self.messages
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks  # keep alive as long as the instance
        location = resource_location(folder, self.info.is_pythonfmu)
        path_length = len(sys.path)
        slave = self._slave
        slave.callbacks = callbacks
        slave.component = slave.fmi2Instantiate(
            self.name.encode("utf-8"), 1, self.info.guid.encode("utf-8"),  # fmi2CoSimulation
            location.encode("utf-8"), ctypes.byref(callbacks), 0, 1)
        _dedupe_sys_path(path_length)
        if slave.component is None:
            _log_sinks.pop(self._log_id, None)
            self._unload()
            raise FMUError(self.name, "fmi2Instantiate",
                           reason=self.reason("fmi2Instantiate returned NULL"))
        self.component = self._slave.component
        dll = self._slave.dll
        self.set_real = dll.fmi2SetReal
        self.get_real = dll.fmi2GetReal
        self.do_step_raw = dll.fmi2DoStep

    def _unload(self) -> None:
        slave, self._slave = self._slave, None
        if slave is not None:
            try:
                slave.freeLibrary()
            except Exception:
                pass

    def close(self) -> None:
        """Release the instance and unload the library; idempotent, never raises.

        * normally: fmi2Terminate (once initialisation was entered), fmi2FreeInstance;
        * after fmi2Error: fmi2FreeInstance only (FMI 2.0 allows nothing else);
        * after fmi2Fatal: no call at all, as FMI 2.0 demands; the instance is abandoned
          (its memory is not reclaimed). This matters for pythonfmu 0.7.0: when Python
          code raises, its ``handle_py_exception`` already releases the slave's Python
          objects (``cleanPyObject``), and the destructor that fmi2FreeInstance runs
          releases them again; that double release corrupts the interpreter's memory and
          crashed a later garbage collection in tests here.

        In every case the library handle is released (fmpy's ``freeLibrary``), so that
        the library is unloaded once its last instance is gone. A pythonfmu library
        still loaded when the process exits runs its static destructor (the ``pyState``
        shared pointer) before its ``__attribute__((destructor))`` function, which then
        resets the destroyed pointer: a use after free that valgrind shows and that
        aborted test processes at exit ("corrupted double-linked list").
        """
        slave = self._slave
        if slave is None:
            return
        component, self.component = self.component, None
        try:
            if component is not None and self._last_bad_status == _FATAL:
                _abandoned.append(self._callbacks)
            elif component is not None:
                if self._initialised and self._last_bad_status != _ERROR:
                    try:
                        slave.dll.fmi2Terminate(component)
                    except Exception:
                        pass
                slave.dll.fmi2FreeInstance(component)
        except Exception:
            pass
        finally:
            self._initialised = False
            self.set_real = self.get_real = self.do_step_raw = None
            _log_sinks.pop(self._log_id, None)
            self._unload()

    # -- checked calls ---------------------------------------------------------------

    def reason(self, fallback: str = "", count: int = 5) -> str:
        """The FMU's latest log messages, warnings and errors first choice.

        Parameters
        ----------
        fallback : str
            Returned when the FMU logged nothing.
        count : int
            At most this many messages: the latest of status Warning or worse, or, when
            there are none, the latest of any status.

        Returns
        -------
        str
            One message per line, latest last.
        """
        messages = [m for m in self.messages if m.status >= 1] or list(self.messages)
        text = "\n".join(str(m) for m in messages[-count:])
        return text or fallback

    def error(
        self,
        call: str,
        status: int | None,
        time: float | None = None,
        variable: str | None = None,
        fallback: str = "",
    ) -> FMUError:
        """Build the :class:`FMUError` of a failed call, quoting the FMU's log.

        Also records an Error or Fatal status, which restricts what :meth:`close` may call.
        """
        if status in (_ERROR, _FATAL):
            self._last_bad_status = max(self._last_bad_status, status)
        return FMUError(self.name, call, status, time, variable, self.reason(fallback))

    def _check(self, call: str, status: int, time=None, variable=None) -> None:
        if status == _WARNING:
            self.note_warning(call, time, variable)
        elif status != 0:
            raise self.error(call, status, time, variable)

    def check(self, call: str, status: int, time: float | None = None,
              variable: str | None = None) -> None:
        """Raise :class:`FMUError` for a status other than OK and Warning; record a
        Warning (:meth:`note_warning`) and go on."""
        self._check(call, status, time, variable)

    def note_warning(self, call: str, time: float | None, variable: str | None = None) -> None:
        """Record an fmi2Warning (the run goes on) and log it with the FMU's message.

        Appends a :class:`StatusWarning` to :attr:`warnings` and logs it on the
        ``orchestrator.cosim`` logger at WARNING level.
        """
        warning = StatusWarning(self.name, call, time, variable, self.reason())
        self.warnings.append(warning)
        _logger.warning("%s", warning)

    def logged_errors_since(self, mark: int) -> list[LogMessage]:
        """Messages of status Error or worse logged after ``LOG_SEQ[0]`` was ``mark``."""
        return [m for m in self.messages if m.seq > mark and m.status >= _ERROR]

    def terminated(self) -> bool:
        """Ask ``fmi2GetBooleanStatus(fmi2Terminated)`` (after an fmi2Discard).

        Returns
        -------
        bool
            True when the FMU says it has ended the simulation; False when it says
            otherwise or the call does not return fmi2OK.
        """
        value = ctypes.c_int(0)
        function = self._live().dll.fmi2GetBooleanStatus
        status = function(ctypes.c_void_p(self.component), ctypes.c_int(_TERMINATED),
                          ctypes.byref(value))
        return status == 0 and bool(value.value)

    def typed_ports(self, names: Sequence[str]) -> TypedPorts:
        """The non-Real variables ``names`` as one :class:`TypedPorts` (read or set)."""
        return TypedPorts(self, names)

    def _live(self) -> FMU2Slave:
        if self._slave is None or self.component is None:
            raise RuntimeError(f"{self.name}: not instantiated")
        return self._slave

    def setup_experiment(self, t_start: float, t_stop: float | None = None) -> None:
        """Call fmi2SetupExperiment (no tolerance)."""
        dll = self._live().dll
        status = dll.fmi2SetupExperiment(
            self.component, 0, 0.0, t_start, 0 if t_stop is None else 1, t_stop or 0.0
        )
        self._check("fmi2SetupExperiment", status, t_start)

    def set_parameters(self, values: Mapping[str, object]) -> None:
        """Set variables by name (one call each, so that an error names the variable).

        Parameters
        ----------
        values : Mapping[str, object]
            Name to value; each value is converted with :func:`coerce_value`.
        """
        dll = self._live().dll
        for var_name, raw in values.items():
            var = self.info.variables.get(var_name)
            if var is None:
                raise ValueError(f"{self.name}: no variable {var_name!r}")
            value = coerce_value(var, raw)
            vr = (fmi2ValueReference * 1)(var.value_reference)
            if var.type == "Real":
                call, status = "fmi2SetReal", dll.fmi2SetReal(
                    self.component, vr, 1, (ctypes.c_double * 1)(value)
                )
            elif var.type in ("Integer", "Enumeration"):
                call, status = "fmi2SetInteger", dll.fmi2SetInteger(
                    self.component, vr, 1, (ctypes.c_int * 1)(value)
                )
            elif var.type == "Boolean":
                call, status = "fmi2SetBoolean", dll.fmi2SetBoolean(
                    self.component, vr, 1, (ctypes.c_int * 1)(int(value))
                )
            else:
                call, status = "fmi2SetString", dll.fmi2SetString(
                    self.component, vr, 1, (ctypes.c_char_p * 1)(value.encode("utf-8"))
                )
            self._check(call, status, variable=var_name)

    def enter_initialization_mode(self) -> None:
        """Call fmi2EnterInitializationMode."""
        status = self._live().dll.fmi2EnterInitializationMode(self.component)
        self._initialised = True  # from here on, terminate before freeing
        self._check("fmi2EnterInitializationMode", status)

    def exit_initialization_mode(self) -> None:
        """Call fmi2ExitInitializationMode."""
        status = self._live().dll.fmi2ExitInitializationMode(self.component)
        self._check("fmi2ExitInitializationMode", status)

    def set_inputs(self, time: float | None = None) -> None:
        """Pass :attr:`in_values` to the FMU (one fmi2SetReal); nothing without inputs."""
        if self.n_in:
            status = self.set_real(self.component, self.in_vr, self.n_in, self.in_array)
            self._check("fmi2SetReal", status, time)

    def get_outputs(self, time: float | None = None) -> np.ndarray:
        """Read the outputs into :attr:`out_values` (one fmi2GetReal) and return it."""
        if self.n_out:
            status = self.get_real(self.component, self.out_vr, self.n_out, self.out_array)
            self._check("fmi2GetReal", status, time)
        return self.out_values

    def do_step(self, time: float, step: float) -> None:
        """Call fmi2DoStep(time, step); raise :class:`FMUError` unless it returns OK."""
        status = self.do_step_raw(self.component, time, step, 1)
        self._check("fmi2DoStep", status, time)

    def get_values(self, names: Iterable[str]) -> dict[str, float]:
        """Read Real variables by name (slow path: tests and diagnostics)."""
        names = list(names)
        vr = self._vrs(names)
        out = (fmi2Real * max(len(names), 1))()
        status = self._live().dll.fmi2GetReal(self.component, vr, len(names), out)
        self._check("fmi2GetReal", status)
        return dict(zip(names, out[: len(names)], strict=True))

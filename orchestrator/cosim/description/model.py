"""An FMU's model description, read without instantiating it (docs/cosim.md).

:func:`fmu_info` reads ``modelDescription.xml`` (with fmpy, from the zip, within the
archive limits, no extraction) and the quadfmu vendor annotation (with
:mod:`xml.etree`), cached per process by (path, size, mtime). The annotation names the
outputs that describe the interval [t_k, t_{k+1}) rather than the instant t_{k+1}
(docs/timing.md, Interval and instant outputs)::

    <VendorAnnotations>
      <Tool name="quadfmu"><Timing interval="w1 w2 w3 w4 T_act saturated"/></Tool>
    </VendorAnnotations>

No annotation means no interval outputs.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from xml.etree import ElementTree

from fmpy.model_description import read_model_description

from orchestrator.cosim.description.archive import (
    ArchiveError,
    check_archive,
    check_xml,
    read_member,
)
from orchestrator.cosim.registry import CACHE_LOCK, INFO_CACHE

__all__ = ["MODEL_DESCRIPTION", "VENDOR_TOOL", "DefaultExperiment", "FMUFormatError",
           "FMUInfo", "Variable", "check_runnable", "file_key", "fmu_info",
           "read_dependencies", "read_interval_outputs"]

#: Name of the quadfmu tool in ``<VendorAnnotations>``.
VENDOR_TOOL = "quadfmu"

class FMUFormatError(ValueError):
    """An FMU file that is not a usable FMI 2.0 co-simulation FMU."""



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


def file_key(path: Path) -> tuple[str, int, int]:
    """(path, size, mtime_ns): the key of a file version in the process-wide caches."""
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
    key = file_key(path)
    with CACHE_LOCK:
        cached = INFO_CACHE.get(key)
    if cached is not None:
        return cached
    info = _read_info(path)
    with CACHE_LOCK:
        INFO_CACHE[key] = info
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



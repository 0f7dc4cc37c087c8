"""Where a component's FMU file is found, and which build it comes from (docs/cosim.md,
FMU look-up).

The look-up reads three fields of an assembly (:class:`FMUFolder`), so it does not
import the model, which calls it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

from orchestrator.cosim.description.model import FMUFormatError, FMUInfo, fmu_info
from orchestrator.cosim.system.errors import AssemblyError, suggest

__all__ = ["FMUFolder", "component_info", "fmu_build", "fmu_places", "locate_fmu"]


class FMUFolder(Protocol):
    """What the look-up reads of an :class:`~orchestrator.cosim.system.model.Assembly`."""

    @property
    def fmu_dir(self) -> Path: ...

    @property
    def fmu_dir_origin(self) -> str: ...

    @property
    def fmu_dir_given(self) -> bool: ...


def fmu_places(assembly: FMUFolder, fmu: str | os.PathLike) -> tuple[tuple[Path, str], ...]:
    """Where the FMU file ``fmu`` of a component is looked for, in order, as (file, what
    the place is) (docs/cosim.md, FMU look-up).

    An absolute path is its own only place. A relative one is looked for in the
    assembly's ``fmu_dir`` (the file's ``fmu_dir``, relative to the file, or the folder
    given by ``--fmu-dir`` / ``fmu_dir=``, which replaces it); a bare file name then in
    quadfmu's packaged FMUs (:func:`orchestrator.resources.fmu_dir`), which hold only
    quadfmu's own FMUs.
    """
    from orchestrator import resources

    path = Path(fmu)
    if path.is_absolute():
        return ((path.resolve(), "the absolute path in the assembly"),)
    first = (Path(assembly.fmu_dir) / path).resolve()
    places = [(first, assembly.fmu_dir_origin or "the assembly's fmu_dir")]
    if len(path.parts) == 1:
        packaged = (resources.fmu_dir() / path.name).resolve()
        if packaged != first and packaged.is_file():
            places.append((packaged, "quadfmu's packaged FMUs"))
    return tuple(places)


def locate_fmu(assembly: FMUFolder, fmu: str | os.PathLike, component: str) -> Path:
    """The file of the FMU ``fmu``: the first of :func:`fmu_places` that exists.

    Raises
    ------
    AssemblyError
        Naming every place looked in, the closest FMU file name there, and
        ``--fmu-dir``.
    """
    if assembly.fmu_dir_given and not Path(assembly.fmu_dir).is_dir():
        raise AssemblyError(f"{assembly.fmu_dir_origin}: {assembly.fmu_dir} is not a folder")
    places = fmu_places(assembly, fmu)
    for path, _ in places:
        if path.is_file():
            return path
    from orchestrator import resources

    first = places[0][0]
    names = sorted({p.name for path, _ in places if path.parent.is_dir()
                    for p in path.parent.glob("*.fmu")})
    looked = "; ".join(f"{path.parent} ({what})" for path, what in places)
    packaged = resources.fmu_dir()
    if len(places) == 1 and len(Path(fmu).parts) == 1 and packaged.is_dir():
        own = sorted(p.name for p in packaged.glob("*.fmu"))
        looked += f"; not among quadfmu's packaged FMUs in {packaged} ({', '.join(own)})"
        names = sorted({*names, *own})
    raise AssemblyError(
        f"component {component!r}: FMU file not found: {first}; looked in: {looked}"
        f"{suggest(Path(fmu).name, names)}; --fmu-dir DIR names the folder of the FMUs"
    )


def component_info(path: Path, component: str) -> FMUInfo:
    """The description of a component's FMU file; a missing or malformed file refused as
    an :class:`AssemblyError` naming the component."""
    try:
        return fmu_info(path)
    except FileNotFoundError:
        folder = path.parent
        names = [p.name for p in folder.glob("*.fmu")] if folder.is_dir() else []
        raise AssemblyError(
            f"component {component!r}: FMU file not found: {path}{suggest(path.name, names)}"
        ) from None
    except FMUFormatError as exc:
        raise AssemblyError(f"component {component!r}: {exc}") from None


def fmu_build(path: Path) -> str | None:
    """The build an FMU comes from: the ``bundle`` digest of its quadfmu ``Timing``
    annotation (one digest for every FMU of one ``quadfmu build``), None for an FMU
    without one (anybody else's)."""
    import zipfile
    from xml.etree import ElementTree

    try:
        with zipfile.ZipFile(path) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        return None
    for tool in root.findall("VendorAnnotations/Tool"):
        if tool.get("name") == "quadfmu":
            for timing in tool.findall("Timing"):
                if timing.get("bundle"):
                    return timing.get("bundle")
    return None

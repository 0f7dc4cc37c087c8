"""SSP 1.0 archives: write an assembly as one, and read one (ours or another tool's).

:func:`write_ssp` writes an :class:`~orchestrator.cosim.assembly.Assembly` as an SSP 1.0 archive:
``SystemStructure.ssd`` (one flat system: components with their Real input and output
connectors, the connections, one inline parameter binding per component, the units of the
connectors, the default experiment) and the FMUs under ``resources/``. What SSP 1.0 has no
element for is kept in ``org.quadfmu`` annotations: the base step, the ordering and the
Gauss-Seidel order, the record patterns (system level), and each component's role,
``every`` and ``feedthrough`` (component level). The archive is deterministic: the same
assembly and FMUs give the same bytes.

:func:`read_ssp` reads an archive back into an Assembly (extracted once into a cache folder
keyed by the archive's content hash), and :func:`load_ssp` is what
:func:`orchestrator.cosim.load.load_assembly` calls for a path ending in ``.ssp``. The
supported subset is documented in ``docs/ssp.md``; anything outside it is refused with an
:class:`~orchestrator.cosim.assembly.AssemblyError` that names the element. Without our
annotation an archive runs Jacobi (docs/timing.md, Jacobi ordering) with h = 1 ms unless the
libcosim (OSP)
``FixedStepAlgorithm`` annotation gives a step; a missing ``stopTime`` means
``startTime + 1 s`` (as in ``fmpy.ssp``).

The SSD is written with :mod:`xml.etree.ElementTree` rather than pyssp-standard: the
output is byte-stable (pyssp-standard stamps the generation time and zips with the current
time), and reading must see every element to refuse the unsupported ones.
pyssp-standard's SSP 1.0 schemas validate what is written (tests/exchange/test_ssp.py).
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
import time
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from orchestrator.cosim.archive import (
    LIMITS,
    ArchiveError,
    Limit,
    check_archive,
    check_xml,
    unpack,
)
from orchestrator.cosim.archive import limits as archive_limits
from orchestrator.cosim.archive import parse as parse_limit
from orchestrator.cosim.assembly import (
    Assembly,
    AssemblyError,
    Component,
    Connection,
    Experiment,
    check_assembly,
)
from orchestrator.cosim.files import atomic_write_json, atomic_write_with
from orchestrator.cosim.fmu import FMUFormatError, FMUInfo, fmu_info

__all__ = [
    "ANNOTATION_TYPE",
    "DEFAULT_STEP",
    "NS",
    "SSD_NAME",
    "Unit",
    "cache_root",
    "clean_cache",
    "dumps_ssd",
    "load_ssp",
    "parse_unit",
    "read_ssp",
    "write_ssp",
]

#: XML namespaces of SSP 1.0 and of our annotations.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "qf": "urn:quadfmu:ssp:1",
}
#: ``type`` of our ``ssc:Annotation`` elements.
ANNOTATION_TYPE = "org.quadfmu"
#: libcosim's (Open Simulation Platform) annotation type; its step is read if present.
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
#: The default SSD of an archive.
SSD_NAME = "SystemStructure.ssd"
#: Base step used when an archive names none (the default h of docs/timing.md, Communication
#: points), s.
DEFAULT_STEP = 1e-3
#: Stop time used when DefaultExperiment has none: startTime + this, s (as fmpy.ssp).
DEFAULT_DURATION = 1.0

_FMU_MIME = "application/x-fmu-sharedlibrary"
_PARAMETER_SET_MIME = "application/x-ssp-parameter-set"
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_TYPES = ("Real", "Integer", "Boolean", "String")

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, local: str) -> str:
    return f"{{{NS[prefix]}}}{local}"


def _label(tag: str) -> str:
    """``{ns}local`` as ``prefix:local`` for messages."""
    if tag.startswith("{"):
        uri, _, local = tag[1:].partition("}")
        for prefix, known in NS.items():
            if known == uri:
                return f"{prefix}:{local}"
        return f"{{{uri}}}{local}"
    return tag


# ---------------------------------------------------------------------------------------
# Units (connector units become ssc:Unit definitions with SI base exponents)
# ---------------------------------------------------------------------------------------

_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS = {
    "1": {},
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "Hz": {"s": -1}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
_FACTOR = re.compile(r"([A-Za-z]+|1)(-?\d+)?")


@dataclass(frozen=True)
class Unit:
    """A unit as SSP describes it: a name and SI base-unit exponents.

    Attributes
    ----------
    name : str
        As in the FMU (``"N.m.s2/rad2"``).
    exponents : tuple of (str, int)
        Non-zero exponents of ``kg m s A K mol cd rad``, in that order.
    """

    name: str
    exponents: tuple[tuple[str, int], ...]


def parse_unit(name: str) -> Unit | None:
    """Parse a unit name of the form ``N.m.s2/rad2`` or ``1/(kg.m2)``.

    Factors are joined by ``.``, an integer after a symbol is its exponent, one ``/``
    divides (the divisor may be in parentheses). Known symbols: the SI base units, ``rad``,
    ``1``, and ``N J W Pa Hz V``.

    Returns
    -------
    Unit or None
        None when the name does not parse (the connector is then written without unit).
    """
    num, sep, den = name.strip().partition("/")
    if not num or "/" in den or (sep and not den):
        return None
    if den.startswith("(") and den.endswith(")"):
        den = den[1:-1]
    exps: dict[str, int] = {}
    for part, sign in ((num, 1), (den, -1)):
        if not part:
            continue
        for factor in part.split("."):
            match = _FACTOR.fullmatch(factor)
            if match is None or match.group(1) not in _SYMBOLS:
                return None
            power = int(match.group(2) or 1)
            for base, e in _SYMBOLS[match.group(1)].items():
                exps[base] = exps.get(base, 0) + sign * power * e
    return Unit(name, tuple((b, exps[b]) for b in _BASE if exps.get(b)))


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------


def _format_value(value: object, type_: str) -> str:
    if type_ == "Real":
        return repr(float(value))
    if type_ == "Integer":
        return str(int(value))
    if type_ == "Boolean":
        return "true" if value else "false"
    return str(value)


def _ssp_type(fmi_type: str) -> str:
    """The SSP type of an FMI type: Enumeration is carried as Integer (as the master
    carries it), the others keep their name."""
    return "Integer" if fmi_type == "Enumeration" else fmi_type


def _annotation(parent: ET.Element, prefix: str, local: str, attrib: Mapping[str, str]):
    annotations = ET.SubElement(parent, _q(prefix, "Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc", "Annotation"), type=ANNOTATION_TYPE)
    return ET.SubElement(annotation, _q("qf", local), dict(attrib))


def _resource_names(assembly: Assembly) -> dict[str, str]:
    """Component name -> archive path of its FMU (``resources/<file name>``)."""
    by_name: dict[str, Path] = {}
    out = {}
    for comp in assembly.components:
        path = assembly.fmu_path(comp.name)
        other = by_name.setdefault(path.name, path)
        if other != path and other.read_bytes() != path.read_bytes():
            raise AssemblyError(
                f"component {comp.name!r}: two different FMU files are called {path.name!r} "
                f"({other} and {path}); an SSP keeps them side by side in resources/"
            )
        out[comp.name] = f"resources/{path.name}"
    return out


def dumps_ssd(assembly: Assembly) -> bytes:
    """The ``SystemStructure.ssd`` of an assembly (UTF-8 bytes).

    Parameters
    ----------
    assembly : Assembly
        Checked against its FMUs here (parameter types come from the model descriptions).

    Returns
    -------
    bytes

    Raises
    ------
    AssemblyError
    """
    checked = check_assembly(assembly)
    exp = assembly.experiment
    sources = _resource_names(assembly)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": assembly.name, "generationTool": "quadfmu",
    })
    system = ET.SubElement(root, _q("ssd", "System"), {"name": assembly.name})
    if assembly.description:
        system.set("description", assembly.description)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    units: dict[str, Unit] = {}
    for comp in assembly.components:
        info = checked.infos[comp.name]
        attrib = {"name": comp.name}
        if comp.description:
            attrib["description"] = comp.description
        attrib.update(type=_FMU_MIME, source=sources[comp.name],
                      implementation="CoSimulation")
        element = ET.SubElement(elements, _q("ssd", "Component"), attrib)
        connectors = ET.SubElement(element, _q("ssd", "Connectors"))
        for var in info.variables.values():
            if var.causality not in ("input", "output"):
                continue
            conn = ET.SubElement(connectors, _q("ssd", "Connector"),
                                 {"name": var.name, "kind": var.causality})
            typed = ET.SubElement(conn, _q("ssc", _ssp_type(var.type)))
            unit = parse_unit(var.unit) if var.unit and var.type == "Real" else None
            if unit is not None:
                typed.set("unit", unit.name)
                units[unit.name] = unit
        if not len(connectors):
            element.remove(connectors)
        params = checked.parameters[comp.name]
        if params:
            bindings = ET.SubElement(element, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": comp.name})
            plist = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in params.items():
                type_ = _ssp_type(info.variables[pname].type)
                par = ET.SubElement(plist, _q("ssv", "Parameter"), {"name": pname})
                ET.SubElement(par, _q("ssv", type_), {"value": _format_value(value, type_)})
        attrib = {"every": str(comp.every),
                  "feedthrough": "true" if comp.feedthrough else "false"}
        if comp.role:
            attrib["role"] = comp.role
        _annotation(element, "ssd", "Component", attrib)
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for link in assembly.links():
        ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": link.source, "startConnector": link.output,
            "endElement": link.target, "endConnector": link.input,
        })
    if not len(connections):
        system.remove(connections)
    attrib = {"step": repr(float(exp.step)), "ordering": exp.ordering}
    if exp.order:
        attrib["order"] = " ".join(exp.order)
    info_elem = _annotation(system, "ssd", "Assembly", attrib)
    for pattern in assembly.record or ():
        ET.SubElement(info_elem, _q("qf", "Record"), {"signals": pattern})
    if assembly.record is not None and not assembly.record:
        info_elem.set("record", "none")
    if units:
        units_elem = ET.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units):
            unit_elem = ET.SubElement(units_elem, _q("ssc", "Unit"), {"name": name})
            ET.SubElement(unit_elem, _q("ssc", "BaseUnit"),
                          {b: str(e) for b, e in units[name].exponents})
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), {
        "startTime": repr(float(exp.t_start)), "stopTime": repr(float(checked.t_end)),
    })
    ET.indent(root, space="  ")
    text = ET.tostring(root, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n").encode("utf-8")


def _zip_entry(archive: zipfile.ZipFile, name: str, data: bytes, compress: bool) -> None:
    entry = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
    entry.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    entry.external_attr = 0o644 << 16
    archive.writestr(entry, data)


def write_ssp(assembly: Assembly, path: str | os.PathLike) -> Path:
    """Write an assembly and its FMUs as an SSP 1.0 archive, atomically.

    Parameters
    ----------
    assembly : Assembly
    path : str or PathLike
        The ``.ssp`` file to write (replaced if it exists).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    AssemblyError
        If the assembly does not check against its FMUs.
    """
    path = Path(path)
    ssd = dumps_ssd(assembly)
    files: dict[str, Path] = {}
    for comp in assembly.components:
        files.setdefault(f"resources/{assembly.fmu_path(comp.name).name}",
                         assembly.fmu_path(comp.name))

    def write(handle) -> None:
        with zipfile.ZipFile(handle, "w") as archive:
            _zip_entry(archive, SSD_NAME, ssd, compress=True)
            for name in sorted(files):
                _zip_entry(archive, name, files[name].read_bytes(), compress=False)

    atomic_write_with(path, write)
    return path


# ---------------------------------------------------------------------------------------
# Extraction
# ---------------------------------------------------------------------------------------


def cache_root() -> Path:
    """Where archives are extracted: ``$QUADFMU_CACHE/ssp``, else
    ``$XDG_CACHE_HOME/quadfmu/ssp``, else ``~/.cache/quadfmu/ssp``."""
    base = os.environ.get("QUADFMU_CACHE")
    if base:
        return Path(base) / "ssp"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "quadfmu" / "ssp"


#: The cache's bound: the environment variable and its default (docs/ssp.md, The cache).
CACHE_LIMIT = Limit("QUADFMU_SSP_CACHE_BYTES", 2 << 30,
                    "bytes the SSP cache may hold before its least recently used entries "
                    "are removed", True)
#: A temporary or stale folder in the cache that nobody holds is removed once this old, s.
STALE_AFTER = 3600.0
_COMPLETE = ".complete"  # JSON: the archive's sha256, its path, the bytes unpacked
_LOCK = ".lock"  # shared flock while a process uses the entry, exclusive to remove it
_held: dict[Path, int] = {}  # entries this process uses: their locks, kept until exit


def cache_bound() -> int:
    """The cache's bound in bytes (``QUADFMU_SSP_CACHE_BYTES``, default 2 GiB)."""
    text = os.environ.get(CACHE_LIMIT.variable)
    return CACHE_LIMIT.default if not text else parse_limit(CACHE_LIMIT, text)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _lock(folder: Path, mode: int) -> int | None:
    """An flock on ``folder/.lock`` (non-blocking); None when another process holds it."""
    try:
        fd = os.open(folder / _LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o644)
    except OSError:
        return None
    try:
        fcntl.flock(fd, mode | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _hold(folder: Path) -> bool:
    """Mark an entry as in use by this process (until exit); False if being removed."""
    if folder in _held:
        return True
    fd = _lock(folder, fcntl.LOCK_SH)
    if fd is None:
        return False
    _held[folder] = fd
    return True


def _unhold(folder: Path) -> None:
    fd = _held.pop(folder, None)
    if fd is not None:
        os.close(fd)


def _verify(dest: Path, digest: str, archive: zipfile.ZipFile) -> bool:
    """Whether a cache entry holds exactly the archive keyed ``digest``: the digest it was
    made for, then every entry of the archive (whose bytes gave ``digest``) present with
    its size and CRC-32 from the archive's own directory, and nothing else."""
    try:
        stamp = json.loads((dest / _COMPLETE).read_text(encoding="utf-8"))
        if stamp.get("sha256") != digest:
            return False
        expected = {i.filename: i for i in archive.infolist() if not i.is_dir()}
        found = {p.relative_to(dest).as_posix() for p in dest.rglob("*")
                 if p.is_file() or p.is_symlink()} - {_COMPLETE, _LOCK}
        if found != set(expected):
            return False
        for name, info in expected.items():
            file = dest / name
            if file.is_symlink() or file.stat().st_size != info.file_size:
                return False
            crc = 0
            with file.open("rb") as handle:
                for block in iter(lambda h=handle: h.read(1 << 20), b""):
                    crc = zlib.crc32(block, crc)
            if crc != info.CRC:
                return False
    except (OSError, ValueError, AttributeError):
        return False
    return True


def _remove(folder: Path, root: Path) -> bool:
    """Remove a cache folder unless a process holds it (then False)."""
    fd = _lock(folder, fcntl.LOCK_EX) if folder.is_dir() else None
    if fd is None:
        return False
    try:  # out of the way at once, then removed: a reader never sees half an entry
        aside = Path(tempfile.mkdtemp(prefix=".removing-", dir=root))
        os.replace(folder, aside / "entry")
        shutil.rmtree(aside, ignore_errors=True)
    except OSError:
        return False
    finally:
        os.close(fd)
    return True


def clean_cache(root: Path | None = None, keep: Iterable[Path] = ()) -> list[Path]:
    """Bound and clean the SSP cache; never remove an entry a process uses.

    Removes the temporary and stale folders nobody holds (older than
    :data:`STALE_AFTER`), entries that are not complete, and then, least recently used
    first, complete entries until the cache holds at most :func:`cache_bound` bytes.
    Entries held by a process (this one's included) and ``keep`` stay.

    Returns
    -------
    list of Path
        The folders removed.
    """
    root = Path(root) if root is not None else cache_root()
    if not root.is_dir():
        return []
    keep = {Path(k) for k in keep} | set(_held)
    now = time.time()
    removed: list[Path] = []
    entries = []
    for folder in root.iterdir():
        if not folder.is_dir() or folder.is_symlink() or folder in keep:
            continue
        stamp = folder / _COMPLETE
        if folder.name.startswith(".") or not stamp.is_file():
            try:
                old = now - folder.stat().st_mtime > STALE_AFTER
            except OSError:
                continue
            if old and _remove(folder, root):
                removed.append(folder)
            continue
        try:
            size = int(json.loads(stamp.read_text(encoding="utf-8")).get("bytes", 0))
            entries.append((stamp.stat().st_mtime, size, folder))
        except (OSError, ValueError, AttributeError):
            if _remove(folder, root):
                removed.append(folder)
    bound = cache_bound()
    total = sum(size for _, size, _ in entries) + sum(
        _entry_bytes(k) for k in keep if k.parent == root)
    for _, size, folder in sorted(entries):  # least recently used first
        if total <= bound:
            break
        if _remove(folder, root):
            removed.append(folder)
            total -= size
    return removed


def _entry_bytes(folder: Path) -> int:
    try:
        return int(json.loads((folder / _COMPLETE).read_text(encoding="utf-8"))["bytes"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _open_archive(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise AssemblyError(f"{path}: not an SSP archive (not a zip file: {exc})") from None


def _extract(path: Path, cache_dir: Path | None) -> tuple[Path, bool]:
    """Extract an archive once into ``<cache>/<stem>-<sha256[:16]>``; return that folder
    and whether this call made it.

    An entry found there is used only when it holds exactly this archive
    (:func:`_verify`); otherwise it is extracted afresh and replaces it. The archive is
    checked against the limits of :mod:`orchestrator.cosim.archive` before and while
    unpacking. The entry is held (a shared lock) until this process exits; the cache is
    then cleaned (:func:`clean_cache`).
    """
    digest = _sha256(path)
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    dest = root / f"{path.stem}-{digest[:16]}"
    with _open_archive(path) as archive:
        try:
            check_archive(archive, path, SSD_NAME, "SSP")
        except ArchiveError as exc:
            raise AssemblyError(str(exc)) from None
        if (dest / _COMPLETE).is_file() and _hold(dest):
            if _verify(dest, digest, archive):
                os.utime(dest / _COMPLETE)  # its last use, for the cleaner
                return dest, False
            _unhold(dest)
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.stem}-", dir=root))
        fd = _lock(tmp, fcntl.LOCK_EX)  # an extraction in progress is not stale
        try:
            try:
                size = unpack(archive, path, tmp, SSD_NAME, "SSP")
            except ArchiveError as exc:
                raise AssemblyError(str(exc)) from None
            atomic_write_json(tmp / _COMPLETE, {"sha256": digest, "archive": str(
                path.resolve()), "bytes": size})
            if dest.exists() and not _remove(dest, root):  # a bad entry another holds
                aside = Path(tempfile.mkdtemp(prefix=".stale-", dir=root))
                os.replace(dest, aside / "entry")
            try:
                os.replace(tmp, dest)
            except OSError:  # another process extracted it first
                shutil.rmtree(tmp, ignore_errors=True)
                if not _hold(dest) or not _verify(dest, digest, archive):
                    raise AssemblyError(f"{path}: its cache folder {dest} changed while "
                                        "it was extracted; try again") from None
                return dest, False
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        finally:
            if fd is not None:
                os.close(fd)
    _hold(dest)
    clean_cache(root, keep=(dest,))
    return dest, True


def _forget(dest: Path) -> None:
    """Remove the entry of an archive that was refused (unless another process uses it)."""
    _unhold(dest)
    _remove(dest, dest.parent)


# ---------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Connector:
    name: str
    kind: str
    type: str | None
    unit: str | None


class _Reader:
    """One pass over an SSD, refusing what is outside the supported subset."""

    def __init__(self, ssd_path: Path, archive: Path):
        self.ssd_path = ssd_path
        self.base = ssd_path.parent
        self.archive = archive

    def refuse(self, where: str, what: str) -> AssemblyError:
        return AssemblyError(f"{self.archive}: {where}: {what} (not in the supported SSP "
                             "subset, docs/ssp.md)")

    # -- helpers ---------------------------------------------------------------------

    def children(self, elem: ET.Element, where: str, handled: Iterable[str],
                 ignored: Iterable[str] = ()) -> dict[str, list[ET.Element]]:
        """Child elements by ``prefix:local``; anything neither handled nor ignored is refused."""
        handled, ignored = set(handled), set(ignored)
        out: dict[str, list[ET.Element]] = {h: [] for h in handled}
        for child in elem:
            if not isinstance(child.tag, str):  # comments, processing instructions
                continue
            label = _label(child.tag)
            if label in handled:
                out[label].append(child)
            elif label not in ignored:
                raise self.refuse(where, f"element <{label}>")
        return out

    def local_file(self, uri: str, where: str) -> Path:
        """A relative URI inside the archive, as a path."""
        parsed = urlparse(uri)
        if parsed.scheme or parsed.netloc or parsed.fragment or parsed.query:
            raise self.refuse(where, f"source {uri!r} (only relative paths inside the archive)")
        rel = PurePosixPath(unquote(parsed.path))
        if rel.is_absolute() or ".." in rel.parts:
            raise self.refuse(where, f"source {uri!r} (only relative paths inside the archive)")
        path = self.base / Path(*rel.parts)
        if not path.is_file():
            raise AssemblyError(f"{self.archive}: {where}: source {uri!r} is not in the archive")
        return path

    @staticmethod
    def annotations(elem: ET.Element | None, local: str) -> ET.Element | None:
        """Our ``qf:<local>`` element in an ``Annotations`` child, if any."""
        if elem is None:
            return None
        for annotation in elem.findall("ssc:Annotation", NS):
            if annotation.get("type") == ANNOTATION_TYPE:
                found = annotation.find(f"qf:{local}", NS)
                if found is not None:
                    return found
        return None

    @staticmethod
    def osp_step(elem: ET.Element | None) -> float | None:
        """libcosim's ``osp:FixedStepAlgorithm baseStepSize`` in an Annotations element."""
        if elem is None:
            return None
        for annotation in elem.findall("ssc:Annotation", NS):
            if annotation.get("type") != OSP_ANNOTATION_TYPE:
                continue
            for node in annotation.iter():
                if isinstance(node.tag, str) and node.tag.endswith("FixedStepAlgorithm"):
                    value = node.get("baseStepSize")
                    if value is not None:
                        return float(value)
        return None

    # -- parameter sets --------------------------------------------------------------

    def parameter_set(self, pset: ET.Element, where: str) -> list[tuple[str, str, object, str]]:
        """(name, type, value, unit) of an ssv:ParameterSet."""
        if pset.tag != _q("ssv", "ParameterSet"):
            raise self.refuse(where, f"element <{_label(pset.tag)}> (expected ssv:ParameterSet)")
        where = f"{where} ssv:ParameterSet {pset.get('name', '')!r}"
        parts = self.children(pset, where, ("ssv:Parameters",),
                              ("ssv:Enumerations", "ssv:Units", "ssv:Annotations"))
        out = []
        for plist in parts["ssv:Parameters"]:
            for par in self.children(plist, where, ("ssv:Parameter",))["ssv:Parameter"]:
                name = par.get("name", "")
                kids = [c for c in par if isinstance(c.tag, str)
                        and c.tag != _q("ssv", "Annotations")]
                if len(kids) != 1:
                    raise self.refuse(f"{where} parameter {name!r}", "expected one value element")
                type_ = _label(kids[0].tag).partition(":")[2]
                if kids[0].tag != _q("ssv", type_) or type_ not in _TYPES:
                    raise self.refuse(f"{where} parameter {name!r}",
                                      f"element <{_label(kids[0].tag)}>")
                text = kids[0].get("value")
                if text is None:
                    raise AssemblyError(f"{self.archive}: {where}: parameter {name!r} has no value")
                try:
                    value = _parse_value(text, type_)
                except ValueError:
                    raise AssemblyError(
                        f"{self.archive}: {where}: parameter {name!r}: {text!r} is not a {type_}"
                    ) from None
                out.append((name, type_, value, kids[0].get("unit")))
        return out

    def bindings(self, elem: ET.Element | None, where: str) -> list[tuple[str, str, object, str]]:
        """Parameters of an ssd:ParameterBindings element, prefixes applied, in order."""
        if elem is None:
            return []
        out = []
        found = self.children(elem, where, ("ssd:ParameterBinding",))["ssd:ParameterBinding"]
        for i, binding in enumerate(found, start=1):
            here = f"{where} ssd:ParameterBinding #{i}"
            mime = binding.get("type", _PARAMETER_SET_MIME)
            if mime != _PARAMETER_SET_MIME:
                raise self.refuse(here, f"type {mime!r}")
            if binding.get("sourceBase", "SSD") != "SSD":
                raise self.refuse(here, "sourceBase='component'")
            parts = self.children(binding, here, ("ssd:ParameterValues",),
                                  ("ssd:Annotations",))
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise self.refuse(here, "element <ssd:ParameterMapping>")
            prefix = binding.get("prefix", "")
            source = binding.get("source")
            sets = []
            if source:
                path = self.local_file(source, here)
                try:
                    sets.append(ET.fromstring(self.xml(path, source)))
                except ET.ParseError as exc:
                    raise AssemblyError(
                        f"{self.archive}: {source}: not valid XML ({exc})") from None
                here = f"{here} ({source})"
            for values in parts["ssd:ParameterValues"]:
                sets.extend(c for c in values if isinstance(c.tag, str))
            for pset in sets:
                out += [(prefix + n, t, v, u) for n, t, v, u in self.parameter_set(pset, here)]
        return out

    # -- components ------------------------------------------------------------------

    def connectors(self, elem: ET.Element | None, where: str) -> dict[str, _Connector]:
        out: dict[str, _Connector] = {}
        if elem is None:
            return out
        for conn in self.children(elem, where, ("ssd:Connector",))["ssd:Connector"]:
            name, kind = conn.get("name", ""), conn.get("kind", "")
            here = f"{where} connector {name!r}"
            if kind not in ("input", "output", "parameter"):
                raise self.refuse(here, f"kind {kind!r}")
            types = [c for c in conn if isinstance(c.tag, str) and c.tag in
                     {_q("ssc", t) for t in (*_TYPES, "Enumeration", "Binary")}]
            self.children(conn, here, (), (*(f"ssc:{t}" for t in _TYPES), "ssc:Enumeration",
                                           "ssc:Binary", "ssd:ConnectorGeometry",
                                           "ssd:Annotations"))
            type_ = _label(types[0].tag).partition(":")[2] if types else None
            if type_ == "Binary" or (kind == "parameter" and type_ == "Enumeration"):
                raise self.refuse(here, f"type ssc:{type_}")
            unit = types[0].get("unit") if types else None
            out[name] = _Connector(name, kind, type_, unit)
        return out

    def component(self, elem: ET.Element) -> tuple[Component, list, dict[str, _Connector]]:
        name = elem.get("name", "")
        where = f"ssd:Component {name!r}"
        if not _NAME.fullmatch(name):
            raise self.refuse(where, "a component name is letters, digits and '_'")
        mime = elem.get("type", _FMU_MIME)
        if mime != _FMU_MIME:
            raise self.refuse(where, f"type {mime!r} (only FMUs, {_FMU_MIME})")
        implementation = elem.get("implementation", "any")
        if implementation not in ("any", "CoSimulation"):
            raise self.refuse(where, f"implementation {implementation!r} (co-simulation only)")
        source = elem.get("source")
        if not source:
            raise AssemblyError(f"{self.archive}: {where} has no source")
        fmu = self.local_file(source, where)
        parts = self.children(elem, where,
                              ("ssd:Connectors", "ssd:ParameterBindings", "ssd:Annotations"),
                              ("ssd:ElementGeometry",))
        connectors = self.connectors(next(iter(parts["ssd:Connectors"]), None), where)
        params = self.bindings(next(iter(parts["ssd:ParameterBindings"]), None), where)
        ours = self.annotations(next(iter(parts["ssd:Annotations"]), None), "Component")
        role, every, feedthrough = "", 1, True
        if ours is not None:
            role = ours.get("role", "")
            try:
                every = int(ours.get("every", "1"))
            except ValueError:
                every = 0
            if every < 1:
                raise AssemblyError(f"{self.archive}: {where}: every = "
                                    f"{ours.get('every')!r}: 'every' must be an integer "
                                    ">= 1") from None
            flag = ours.get("feedthrough", "true")
            if flag not in ("true", "false"):
                raise AssemblyError(f"{self.archive}: {where}: feedthrough = {flag!r}: "
                                    "'feedthrough' must be 'true' or 'false'")
            feedthrough = flag == "true"
        comp = Component(name, str(fmu.relative_to(self.base).as_posix()), role, every,
                         {}, elem.get("description", ""), feedthrough)
        return comp, params, connectors

    # -- the document ----------------------------------------------------------------

    def xml(self, path: Path, name: str) -> bytes:
        """An XML file of the archive: within the XML limit, UTF-8 (SSP 1.0 requires it),
        no entity and no external DTD (:func:`orchestrator.cosim.archive.check_xml`)."""
        lim = archive_limits()
        try:
            if path.stat().st_size > lim.xml:
                raise ArchiveError(
                    f"{self.archive}: {name} is {path.stat().st_size} bytes, more than the "
                    f"limit of {lim.xml} ({LIMITS['xml'].variable})")
            data = path.read_bytes()
            check_xml(data, f"{self.archive}: {name}", "SSP 1.0")
        except ArchiveError as exc:
            raise AssemblyError(str(exc)) from None
        return data

    def read(self) -> Assembly:
        try:
            root = ET.fromstring(self.xml(self.ssd_path, SSD_NAME))
        except ET.ParseError as exc:
            raise AssemblyError(f"{self.archive}: {SSD_NAME}: not valid XML ({exc})") from None
        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise self.refuse(SSD_NAME, f"root element <{_label(root.tag)}> (SSP 1.0 expected)")
        top = self.children(root, SSD_NAME, ("ssd:System", "ssd:DefaultExperiment",
                                             "ssd:Annotations"),
                            ("ssd:Units", "ssd:Enumerations"))
        if len(top["ssd:System"]) != 1:
            raise AssemblyError(f"{self.archive}: {SSD_NAME} has {len(top['ssd:System'])} "
                                "ssd:System elements (one expected)")
        system = top["ssd:System"][0]
        sys_name = system.get("name") or root.get("name") or self.archive.stem
        where = f"ssd:System {sys_name!r}"
        parts = self.children(
            system, where,
            ("ssd:Connectors", "ssd:Elements", "ssd:Connections", "ssd:ParameterBindings",
             "ssd:Annotations", "ssd:SignalDictionaries"),
            ("ssd:ElementGeometry", "ssd:SystemGeometry", "ssd:GraphicalElements"),
        )
        for conns in parts["ssd:Connectors"]:
            if len(conns):
                raise self.refuse(where, "system connectors (ssd:Connectors of the system)")
        if parts["ssd:SignalDictionaries"]:
            raise self.refuse(where, "element <ssd:SignalDictionaries>")

        components: list[Component] = []
        all_params: dict[str, dict[str, tuple[str, object, str]]] = {}
        connectors: dict[str, dict[str, _Connector]] = {}
        for elems in parts["ssd:Elements"]:
            found = self.children(elems, where, ("ssd:Component",))
            for elem in found["ssd:Component"]:
                comp, params, conns = self.component(elem)
                if comp.name in connectors:
                    raise AssemblyError(f"{self.archive}: {where}: two elements are called "
                                        f"{comp.name!r}")
                components.append(comp)
                connectors[comp.name] = conns
                all_params[comp.name] = {n: (t, v, u) for n, t, v, u in params}
        if not components:
            raise AssemblyError(f"{self.archive}: {where} has no components")
        # system-level bindings name parameters hierarchically: component.parameter
        for name, type_, value, unit in self.bindings(
                next(iter(parts["ssd:ParameterBindings"]), None), where):
            comp, sep, pname = name.partition(".")
            if not sep or comp not in all_params or "." in pname:
                raise self.refuse(f"{where} ssd:ParameterBindings",
                                  f"parameter {name!r} (system-level names are "
                                  "'component.parameter' of a component of this system)")
            all_params[comp][pname] = (type_, value, unit)

        links: list[tuple[str, str, str, str]] = []
        for conns in parts["ssd:Connections"]:
            for i, conn in enumerate(self.children(conns, where, ("ssd:Connection",))
                                     ["ssd:Connection"], start=1):
                links.append(self.connection(conn, i, connectors))

        infos = self.check_components(components, connectors, all_params)
        components = [
            dataclasses.replace(c, parameters={
                n: _coerce(v, t, infos[c.name].variables.get(n))
                for n, (t, v, _) in all_params[c.name].items()})
            for c in components
        ]
        experiment, record = self.experiment(
            next(iter(top["ssd:DefaultExperiment"]), None),
            next(iter(parts["ssd:Annotations"]), None), [c.name for c in components])
        # FMUs are looked up in their common folder (resources/), so that a role swap
        # by file name (--position pid) finds the other FMUs the archive carries
        paths = [(self.base / c.fmu).resolve() for c in components]
        folder = Path(os.path.commonpath([p.parent for p in paths]))
        components = [dataclasses.replace(c, fmu=p.relative_to(folder).as_posix())
                      for c, p in zip(components, paths, strict=True)]
        return Assembly(
            name=sys_name,
            experiment=experiment,
            components=tuple(components),
            connections=_bundle(links),
            record=record,
            description=system.get("description", "") or root.get("description", ""),
            fmu_dir=folder,
            source=self.archive.resolve(),
        )

    def connection(self, conn: ET.Element, index: int,
                   connectors: Mapping[str, Mapping[str, _Connector]]):
        where = f"ssd:Connection #{index}"
        ends = [conn.get(k) for k in ("startElement", "startConnector", "endElement",
                                      "endConnector")]
        if not ends[0] or not ends[2]:
            raise self.refuse(where, f"connection {ends[1]!r} -> {ends[3]!r} to or from the "
                              "system itself (element-to-element connections only)")
        where = f"ssd:Connection #{index} {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}"
        self.children(conn, where, (), ("ssd:ConnectionGeometry", "ssd:Annotations"))
        found = []
        for element, name in ((ends[0], ends[1]), (ends[2], ends[3])):
            if element not in connectors:
                raise AssemblyError(f"{self.archive}: {where}: no element {element!r}")
            connector = connectors[element].get(name or "")
            if connector is None:
                raise AssemblyError(f"{self.archive}: {where}: element {element!r} declares no "
                                    f"connector {name!r}")
            found.append(connector)
        start, end = found
        if (start.kind, end.kind) == ("input", "output"):  # written end to start
            ends = [ends[2], ends[3], ends[0], ends[1]]
            start, end = end, start
        if (start.kind, end.kind) != ("output", "input"):
            raise self.refuse(where, f"a connection from a {start.kind} to a {end.kind} "
                              "(output to input only)")
        if (start.unit and end.unit and start.unit != end.unit
                and conn.get("suppressUnitConversion", "false") not in ("true", "1")):
            raise self.refuse(where, f"unit conversion {start.unit!r} -> {end.unit!r}")
        return ends[0], ends[1], ends[2], ends[3]

    def check_components(self, components, connectors, params) -> dict[str, FMUInfo]:
        """Connectors and parameter units against the model descriptions."""
        infos = {}
        for comp in components:
            where = f"ssd:Component {comp.name!r}"
            try:
                info = fmu_info(self.base / comp.fmu)
            except FMUFormatError as exc:
                raise AssemblyError(f"{self.archive}: {where}: {exc}") from None
            infos[comp.name] = info
            for conn in connectors[comp.name].values():
                var = info.variables.get(conn.name)
                if var is None or var.causality != conn.kind:
                    raise AssemblyError(
                        f"{self.archive}: {where}: connector {conn.name!r} ({conn.kind}) is not "
                        f"a{'n' if conn.kind[0] in 'io' else ''} {conn.kind} of {info.path.name}"
                    )
                if conn.type is not None and _ssp_type(conn.type) != _ssp_type(var.type):
                    raise AssemblyError(
                        f"{self.archive}: {where}: connector {conn.name!r} is ssc:{conn.type}, "
                        f"but {info.path.name} declares {conn.name!r} {var.type} (SSP types "
                        "must match the FMU's; Enumeration and Integer count as alike)"
                    )
            for pname, (_, _, unit) in params[comp.name].items():
                var = info.variables.get(pname)
                if var is not None and unit and var.unit and unit != var.unit:
                    raise self.refuse(f"{where} parameter {pname!r}",
                                      f"unit conversion {unit!r} -> {var.unit!r}")
        return infos

    def time_value(self, text: str, what: str, positive: bool = False) -> float:
        """A time attribute, read as the TOML reader reads ``[experiment]``: a finite
        number, positive for a step."""
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise AssemblyError(f"{self.archive}: {what} = {text!r}: must be a number") from None
        if not math.isfinite(value):
            raise AssemblyError(f"{self.archive}: {what} = {text!r}: must be finite")
        if positive and value <= 0.0:
            raise AssemblyError(f"{self.archive}: {what} = {text!r}: a step must be positive")
        return value

    def experiment(self, default: ET.Element | None, annotations: ET.Element | None,
                   names: list[str]) -> tuple[Experiment, tuple[str, ...] | None]:
        t_start, t_end = 0.0, None
        step = None
        if default is not None:
            self.children(default, "ssd:DefaultExperiment", ("ssd:Annotations",))
            t_start = self.time_value(default.get("startTime", "0"),
                                      "ssd:DefaultExperiment startTime")
            if default.get("stopTime") is not None:
                t_end = self.time_value(default.get("stopTime"),
                                        "ssd:DefaultExperiment stopTime")
            step = self.osp_step(default.find("ssd:Annotations", NS))
            if step is not None:
                step = self.time_value(repr(step), "the FixedStepAlgorithm step", True)
        ours = self.annotations(annotations, "Assembly")
        ordering, order, record = None, (), None
        if ours is not None:
            if ours.get("step"):
                step = self.time_value(ours.get("step"),
                                       f"annotation {ANNOTATION_TYPE} step", True)
            ordering = ours.get("ordering") or None
            order = tuple(ours.get("order", "").split())
            patterns = [r.get("signals", "") for r in ours.findall("qf:Record", NS)]
            if patterns:
                record = tuple(patterns)
            elif ours.get("record") == "none":
                record = ()
        step = DEFAULT_STEP if step is None else step
        if t_end is None:
            t_end = t_start + DEFAULT_DURATION
        if ordering is None:
            ordering = "gauss-seidel" if order else "jacobi"
        if ordering not in ("gauss-seidel", "jacobi"):
            raise AssemblyError(f"{self.archive}: annotation {ANNOTATION_TYPE}: ordering "
                                f"{ordering!r} is not gauss-seidel or jacobi")
        return Experiment(step=step, t_end=t_end, t_start=t_start, ordering=ordering,
                          order=order), record


def _parse_value(text: str, type_: str) -> object:
    text = text.strip()
    if type_ == "Real":
        return float(text)
    if type_ == "Integer":
        return int(text)
    if type_ == "Boolean":
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise ValueError(text)
    return text


def _coerce(value: object, ssv_type: str, variable) -> object:
    """An SSV value for an FMU variable (None: unknown, check_assembly names it): an
    Integer value may feed a Real parameter."""
    if variable is not None and variable.type == "Real" and ssv_type == "Integer":
        return float(value)
    return value


def _bundle(links: list[tuple[str, str, str, str]]) -> tuple[Connection, ...]:
    """Consecutive links between the same two components become one Connection."""
    out: list[Connection] = []
    for src, out_name, dst, in_name in links:
        if out and out[-1].source == src and out[-1].target == dst:
            last = out.pop()
            out.append(Connection(src, dst, (*last.signals, (out_name, in_name))))
        else:
            out.append(Connection(src, dst, ((out_name, in_name),)))
    return tuple(out)


def read_ssp(path: str | os.PathLike, cache_dir: str | os.PathLike | None = None) -> Assembly:
    """Read an SSP archive (or an unpacked one: a folder, or its ``.ssd`` file).

    Parameters
    ----------
    path : str or PathLike
        ``.ssp`` file, folder holding ``SystemStructure.ssd``, or an ``.ssd`` file.
    cache_dir : str or PathLike, optional
        Where archives are extracted (default :func:`cache_root`); an archive is extracted
        once, into a folder named after its content hash.

    Returns
    -------
    Assembly
        Components refer to the FMUs in the extraction folder (``fmu_dir``); parameters
        are the bindings, converted to the FMUs' types. Not yet checked against the FMUs
        beyond the connectors (:func:`orchestrator.cosim.assembly.check_assembly` does that).

    Raises
    ------
    AssemblyError
        For a missing or malformed file, and for anything outside the supported subset
        (naming the element).
    """
    path = Path(path)
    if not path.exists():
        raise AssemblyError(f"SSP file not found: {path}")
    if path.is_dir():
        ssd = path / SSD_NAME
    elif path.suffix.lower() == ".ssd":
        ssd = path
    else:
        entry, _ = _extract(path, Path(cache_dir) if cache_dir is not None else None)
        try:
            if not (entry / SSD_NAME).is_file():
                raise AssemblyError(f"{path}: no {SSD_NAME} at the top of the archive")
            return _Reader(entry / SSD_NAME, path).read()
        except AssemblyError:  # a refused archive leaves nothing in the cache
            _forget(entry)
            raise
    if not ssd.is_file():
        raise AssemblyError(f"{path}: no {SSD_NAME} at the top of the archive")
    return _Reader(ssd, path).read()


def load_ssp(path: str | os.PathLike, fmu_dir: str | os.PathLike | None = None,
             check: bool = True) -> Assembly:
    """:func:`read_ssp`, then what :func:`~orchestrator.cosim.load.load_assembly` does after
    reading a file: an optional ``fmu_dir`` override and the check against the FMUs."""
    assembly = read_ssp(path)
    if fmu_dir is not None:
        folder = Path(fmu_dir).resolve()
        comps = tuple(dataclasses.replace(c, fmu=Path(c.fmu).name) for c in assembly.components)
        assembly = dataclasses.replace(assembly, components=comps, fmu_dir=folder)
    if check:
        check_assembly(assembly)
    return assembly

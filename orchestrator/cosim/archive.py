"""Zip archives (FMUs, SSPs) read and unpacked within limits (docs/cosim.md, Archive limits).

Every archive is checked before anything is unpacked, from its central directory: the
number of entries, the sum of the sizes its entries unpack to, the size of its XML
document (``modelDescription.xml`` of an FMU, ``SystemStructure.ssd`` of an SSP), and
every entry's name (no absolute path, no ``..`` part, no backslash, no drive letter).
Then, since the sizes in zip headers can lie, the same limits are held while unpacking:
each entry is copied in blocks and counted, and an entry that gives more bytes than its
header says, or a total past the limit, stops the extraction. Entries are written as
plain files (``O_EXCL | O_NOFOLLOW``): a symbolic link stored in an archive becomes a file
holding the link's text, never a link.

The XML documents must be UTF-8 (FMI 2.0 and SSP 1.0 require it) and declare no entity
and no external DTD (:func:`check_xml`): no external entity is ever resolved and no entity
is expanded (billion laughs).

The limits (:data:`LIMITS`: one source for the defaults) are read from the environment
at each check, so a user adjusts them without code:

=================================  ==========  ========================================
variable                           default     what it bounds
=================================  ==========  ========================================
``QUADFMU_MAX_ARCHIVE_BYTES``      ``1G``      bytes all entries of one archive unpack to
``QUADFMU_MAX_ARCHIVE_ENTRIES``    ``20000``   entries of one archive
``QUADFMU_MAX_XML_BYTES``          ``64M``     bytes of modelDescription.xml or an SSD
=================================  ==========  ========================================

Sizes are whole bytes, or a number with ``K``, ``M`` or ``G`` (binary: ``64M`` is 64 MiB).
"""

from __future__ import annotations

import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

__all__ = ["LIMITS", "ArchiveError", "Limits", "check_archive", "check_xml", "limits",
           "read_member", "unpack"]


class ArchiveError(ValueError):
    """An archive that is unsafe or over a limit (the message names the file and rule)."""


@dataclass(frozen=True)
class Limit:
    """One adjustable limit: its environment variable, default and meaning."""

    variable: str
    default: int
    what: str
    size: bool  # a size in bytes (suffixes allowed) or a count


#: The limits and their defaults (the one source; docs/cosim.md, Archive limits).
LIMITS = {
    "total": Limit("QUADFMU_MAX_ARCHIVE_BYTES", 1 << 30,
                   "bytes all entries of one archive unpack to", True),
    "entries": Limit("QUADFMU_MAX_ARCHIVE_ENTRIES", 20_000, "entries in one archive", False),
    "xml": Limit("QUADFMU_MAX_XML_BYTES", 64 << 20,
                 "bytes of an archive's modelDescription.xml or SSD", True),
}


@dataclass(frozen=True)
class Limits:
    """The limits in force (:func:`limits`)."""

    total: int
    entries: int
    xml: int


_SIZE = re.compile(r"\s*(\d+)\s*([KMG]?)i?B?\s*", re.IGNORECASE)
_SHIFT = {"": 0, "K": 10, "M": 20, "G": 30}


def parse(limit: Limit, text: str) -> int:
    """A limit's value from its environment variable's text (:data:`LIMITS`).

    Raises
    ------
    ArchiveError
        Naming the variable, its value and the rule.
    """
    match = _SIZE.fullmatch(text) if limit.size else re.fullmatch(r"\s*(\d+)\s*", text)
    value = None
    if match:
        value = int(match.group(1)) << (_SHIFT[match.group(2).upper()] if limit.size else 0)
    if not value:
        rule = ("a whole number of bytes >= 1, or one with K, M or G (binary: 64M = 64 MiB)"
                if limit.size else "a whole number >= 1")
        raise ArchiveError(f"environment variable {limit.variable} = {text!r}: must be "
                           f"{rule} (the {limit.what}; default {limit.default})")
    return value


def limits() -> Limits:
    """The limits in force: each environment variable of :data:`LIMITS`, else its default.

    Raises
    ------
    ArchiveError
        For a variable that is not a valid size or count (naming it, its value, the rule).
    """
    values = {}
    for key, limit in LIMITS.items():
        text = os.environ.get(limit.variable)
        values[key] = limit.default if text is None or text == "" else parse(limit, text)
    return Limits(**values)


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n} bytes"


def unsafe_name(name: str) -> bool:
    """Whether an entry's name would point outside the folder it is unpacked into."""
    parts = PurePosixPath(name).parts
    return (name.startswith("/") or "\\" in name or ".." in parts
            or bool(parts and ":" in parts[0]) or "\0" in name)


def check_archive(archive: zipfile.ZipFile, path: Path, xml_name: str, kind: str,
                  lim: Limits | None = None) -> Limits:
    """Check an opened archive's directory against the limits, before unpacking anything.

    Parameters
    ----------
    archive : zipfile.ZipFile
    path : Path
        The archive's file, for the messages.
    xml_name : str
        Its XML document (``modelDescription.xml``, ``SystemStructure.ssd``).
    kind : str
        ``"FMU"`` or ``"SSP"``, for the messages.

    Returns
    -------
    Limits
        The limits checked against.

    Raises
    ------
    ArchiveError
    """
    lim = lim or limits()
    infos = archive.infolist()
    if len(infos) > lim.entries:
        raise ArchiveError(f"{path}: the {kind} has {len(infos)} entries, more than the "
                           f"limit of {lim.entries} ({LIMITS['entries'].variable})")
    total = 0
    for info in infos:
        if unsafe_name(info.filename):
            raise ArchiveError(f"{path}: unsafe entry {info.filename!r} in the {kind}: it "
                               "points outside the archive")
        total += info.file_size
        if info.filename == xml_name and info.file_size > lim.xml:
            raise ArchiveError(
                f"{path}: {xml_name} unpacks to {_mb(info.file_size)}, more than the limit "
                f"of {_mb(lim.xml)} ({LIMITS['xml'].variable})")
    if total > lim.total:
        raise ArchiveError(f"{path}: the {kind} unpacks to {_mb(total)}, more than the "
                           f"limit of {_mb(lim.total)} ({LIMITS['total'].variable})")
    return lim


_BLOCK = 1 << 20


def _copy(archive: zipfile.ZipFile, info: zipfile.ZipInfo, write, path: Path, budget: int,
          what: str) -> int:
    """Stream one entry to ``write`` in blocks; stop past its header's size or ``budget``."""
    count = 0
    try:
        with archive.open(info) as source:
            while True:
                block = source.read(_BLOCK)
                if not block:
                    break
                count += len(block)
                if count > info.file_size or count > budget:
                    raise ArchiveError(
                        f"{path}: entry {info.filename!r} unpacks to more than its header "
                        f"says ({info.file_size} bytes) or than the {what}; refused")
                write(block)
    except zipfile.BadZipFile as exc:
        raise ArchiveError(f"{path}: entry {info.filename!r} does not match its header "
                           f"({exc}); refused") from None
    except (RuntimeError, NotImplementedError, EOFError, OSError) as exc:
        if isinstance(exc, OSError) and exc.filename:
            raise
        raise ArchiveError(f"{path}: entry {info.filename!r} cannot be read ({exc})") from None
    return count


def read_member(archive: zipfile.ZipFile, path: Path, name: str, lim: Limits) -> bytes:
    """Read one entry (the XML document) whole, held to the XML limit while reading.

    Raises
    ------
    KeyError
        When the archive has no such entry.
    ArchiveError
    """
    info = archive.getinfo(name)
    parts: list[bytes] = []
    _copy(archive, info, parts.append, path, lim.xml,
          f"limit of {_mb(lim.xml)} ({LIMITS['xml'].variable})")
    return b"".join(parts)


def unpack(archive: zipfile.ZipFile, path: Path, folder: Path, xml_name: str, kind: str) -> int:
    """Check an archive (:func:`check_archive`), then unpack it into ``folder`` within the
    limits, every entry a plain file. Returns the bytes unpacked.

    Raises
    ------
    ArchiveError
        Over a limit, an unsafe name, a duplicate entry, or data that do not match the
        headers. What was unpacked stays in ``folder`` (the caller removes it).
    """
    lim = check_archive(archive, path, xml_name, kind)
    total = 0
    root = folder.resolve()
    for info in archive.infolist():
        target = root.joinpath(*PurePosixPath(info.filename).parts)
        if unsafe_name(info.filename) or not target.resolve().is_relative_to(root):
            raise ArchiveError(f"{path}: unsafe entry {info.filename!r} in the {kind}: it "
                               "points outside the archive")  # checked above; never here
        if info.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
        try:
            fd = os.open(target, flags, 0o644)
        except FileExistsError:
            raise ArchiveError(f"{path}: entry {info.filename!r} appears twice in the "
                               f"{kind}; refused") from None
        except OSError as exc:
            raise ArchiveError(f"{path}: entry {info.filename!r} cannot be unpacked "
                               f"({exc.strerror or exc})") from None
        with os.fdopen(fd, "wb") as handle:
            total += _copy(archive, info, handle.write, path, lim.total - total,
                           f"limit of {_mb(lim.total)} for the whole {kind} "
                           f"({LIMITS['total'].variable})")
    return total


_ENCODING = re.compile(rb"""^<\?xml[^>]*?\bencoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")
_BOMS = ((b"\xef\xbb\xbf", None), (b"\xff\xfe\x00\x00", "UTF-32"),
         (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16"))


def check_xml(data: bytes, where: str, standard: str) -> None:
    """Refuse an XML document that is not UTF-8 or that declares entities or a DTD.

    Parameters
    ----------
    data : bytes
        The document.
    where : str
        The archive and the document's name, for the message (``"X.fmu:
        modelDescription.xml"``).
    standard : str
        Which standard requires UTF-8 (``"FMI 2.0"``, ``"SSP 1.0"``).

    Raises
    ------
    ArchiveError
    """
    text = data
    for bom, name in _BOMS:
        if data.startswith(bom):
            if name is not None:
                raise ArchiveError(f"{where}: the document is {name} (byte order mark); "
                                   f"{standard} requires UTF-8")
            text = data[len(bom):]
            break
    if text[:2] in (b"<\0", b"\0<"):
        raise ArchiveError(f"{where}: the document is UTF-16 or UCS-2 (no byte order mark); "
                           f"{standard} requires UTF-8")
    match = _ENCODING.match(text.lstrip()[:200])
    if match and match.group(1).decode("ascii").upper().replace("_", "-") not in (
            "UTF-8", "UTF8"):
        raise ArchiveError(f"{where}: the document declares encoding "
                           f"{match.group(1).decode('ascii')!r}; {standard} requires UTF-8")
    try:
        text.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArchiveError(f"{where}: the document is not UTF-8 (byte {exc.start}: "
                           f"{text[exc.start:exc.start + 4]!r}); {standard} requires "
                           "UTF-8") from None
    _check_no_entities(text, where)


def _check_no_entities(data: bytes, where: str) -> None:
    from xml.parsers import expat

    def doctype(name, system_id, public_id, has_internal_subset):
        if system_id or public_id:
            raise ArchiveError(f"{where}: the document refers to an external DTD "
                               f"({system_id or public_id!r}); refused (no DTD is read)")

    def entity(name, *args):
        raise ArchiveError(f"{where}: the document declares the entity {name!r}; refused "
                           "(entities are neither resolved nor expanded)")

    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = entity
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise ArchiveError(f"{where}: not well-formed XML ({exc})") from None

"""The SSP extraction cache: an archive is unpacked once, into a folder keyed by its
content hash, and the cache is kept within a bound (docs/ssp.md, The cache).

An entry a process uses is held by a shared ``flock`` until that process exits
(:func:`release` lets it go earlier); removing an entry takes the lock exclusively, so no
process ever loses an entry under it. The locks this process holds are the one
process-wide table here (``_held``): a lock belongs to the process, not to a run.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import tempfile
import time
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path

from orchestrator.cosim.description.archive import ArchiveError, Limit, check_archive, unpack
from orchestrator.cosim.description.archive import parse as parse_limit
from orchestrator.cosim.files import atomic_write_json
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.ssp_format import SSD_NAME

__all__ = ["CACHE_LIMIT", "STALE_AFTER", "cache_bound", "cache_root", "clean_cache",
           "extract", "forget", "release"]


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


def release(folder: Path) -> None:
    """Let go of an entry this process holds (it may then be removed by a cleaner)."""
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


def extract(path: Path, cache_dir: Path | None) -> tuple[Path, bool]:
    """Extract an archive once into ``<cache>/<stem>-<sha256[:16]>``; return that folder
    and whether this call made it.

    An entry found there is used only when it holds exactly this archive
    (:func:`_verify`); otherwise it is extracted afresh and replaces it. The archive is
    checked against the limits of :mod:`orchestrator.cosim.description.archive` before and while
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
            release(dest)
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


def forget(dest: Path) -> None:
    """Remove the entry of an archive that was refused (unless another process uses it)."""
    release(dest)
    _remove(dest, dest.parent)

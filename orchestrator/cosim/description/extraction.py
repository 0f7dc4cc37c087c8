"""FMUs extracted once per process and file version, under a folder pythonfmu can read.

The folders are registered in :mod:`orchestrator.cosim.registry` and removed at exit by
the process that made them (:func:`remove_extracted`; a forked child inherits the table
but leaves its parent's folders alone). Unpacking holds the archive limits
(docs/cosim.md, Archive limits).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

from orchestrator.cosim.description.archive import ArchiveError, unpack
from orchestrator.cosim.description.model import MODEL_DESCRIPTION, FMUFormatError, file_key
from orchestrator.cosim.description.pythonfmu import uri_safe
from orchestrator.cosim.registry import CACHE_LOCK, EXTRACTED, EXTRACTED_BY, EXTRACTION_ROOTS

__all__ = ["extract_fmu", "extraction_root", "remove_extracted"]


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
    cached = EXTRACTION_ROOTS.get(tmp)
    if cached is not None and cached.is_dir():
        return cached
    candidates = [Path(tmp)]
    if os.name == "posix":
        candidates += [Path("/tmp"), Path("/var/tmp"), Path("/dev/shm")]
    candidates.append(Path.home() / ".cache")
    for folder in candidates:
        if uri_safe(folder) and folder.is_dir() and os.access(folder, os.W_OK | os.X_OK):
            EXTRACTION_ROOTS[tmp] = folder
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
    key = file_key(path)
    with CACHE_LOCK:
        folder = EXTRACTED.get(key)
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
        EXTRACTED[key] = folder
        EXTRACTED_BY[folder] = os.getpid()
        return folder


def remove_extracted() -> None:
    """Remove the folders this process extracted (what exit does; for a host that ends
    the process without running exit handlers, e.g. on a second Ctrl-C)."""
    pid = os.getpid()
    for folder, owner in list(EXTRACTED_BY.items()):
        if owner == pid:
            shutil.rmtree(folder, ignore_errors=True)


atexit.register(remove_extracted)


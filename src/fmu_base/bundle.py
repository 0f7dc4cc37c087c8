"""The code bundled into every FMU, and the guard against mixing builds.

pythonfmu FMUs loaded in one process share one interpreter and one
``sys.modules`` (docs/tools.md#shared-interpreter). Every quadfmu FMU bundles the same packages
(:data:`PACKAGES`), built from the same sources, plus a file
``quadfmu_bundle.txt`` with their content digest. When an FMU starts it
compares that digest with the digest of the packages actually imported in the
process and refuses to start, with a message, when they differ: otherwise it
would silently run another build's code.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

from .boot import DIGEST_FILE, PACKAGES  # noqa: F401 (one source: boot imports nothing)

SUFFIXES = (".py", ".json")

_loaded_digest: str | None = None


def package_files(root: Path):
    """Bundled files of one package directory, sorted, as (relative path, path)."""
    files = [
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix in SUFFIXES and "__pycache__" not in p.parts
    ]
    return sorted((p.relative_to(root.parent).as_posix(), p) for p in files)


def digest_dirs(dirs) -> str:
    """SHA-256 over the bundled files of the given package directories."""
    h = hashlib.sha256()
    for d in dirs:
        for rel, path in package_files(Path(d)):
            h.update(rel.encode())
            h.update(b"\0")
            h.update(path.read_bytes().replace(b"\r\n", b"\n"))
            h.update(b"\0")
    return h.hexdigest()


def loaded_package_dirs():
    """Directories of the bundled packages as imported in this process."""
    import importlib

    return [Path(importlib.import_module(p).__file__).parent for p in PACKAGES]


def loaded_digest() -> str:
    global _loaded_digest
    if _loaded_digest is None:
        _loaded_digest = digest_dirs(loaded_package_dirs())
    return _loaded_digest


def check(resources: str | None, fmu_name: str) -> None:
    """Refuse to start when another build of the bundled packages is loaded.

    Raises
    ------
    RuntimeError
        naming both digests and where the loaded packages come from.
    """
    if not resources:
        return
    f = Path(resources) / DIGEST_FILE
    if not f.exists():
        return
    expected = f.read_text().strip()
    got = loaded_digest()
    if got != expected:
        where = ", ".join(sorted({str(d.parent) for d in loaded_package_dirs()}))
        raise RuntimeError(
            f"{fmu_name}: refusing to start: this FMU (folder {resources}) bundles quadfmu "
            f"code {expected[:12]}, but this process has already loaded a different build "
            f"{got[:12]} from {where}. "
            "Load FMUs built from the same quadfmu sources into one process "
            "(rebuild them with 'quadfmu build'), or run them in separate processes."
        )


def python_info() -> str:
    return f"Python {sys.version.split()[0]}"

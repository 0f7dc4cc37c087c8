"""The FMUs reach the workers as bytes keyed by their sha256 (no shared filesystem).

:class:`FMUCachePlugin` is a Dask ``WorkerPlugin`` holding the FMU files of a study;
its ``setup`` writes each into ``<cache>/<sha256>/<name>.fmu`` unless it is already
there. The cache is a folder of the worker's user (``$QUADFMU_FMU_CACHE``, else
``$XDG_CACHE_HOME/quadfmu/fmus``, else ``~/.cache/quadfmu/fmus``), so it survives
worker restarts, and the plugin runs again on workers that join or restart later.
A file, once written, never changes (it is created with a hard link, never replaced):
the master's extraction cache (keyed by path, size and mtime in
:func:`orchestrator.cosim.fmu.extract_fmu`) then extracts each FMU once per worker process
and reuses it for every later run in that process.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["FMUCachePlugin", "cache_root", "cached_path", "install"]


def cache_root() -> Path:
    """The digest-keyed FMU cache of this user on this machine."""
    env = os.environ.get("QUADFMU_FMU_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "quadfmu" / "fmus"


def cached_path(digest: str, name: str, root: Path | None = None) -> Path:
    """Where the FMU ``name`` with this sha256 lives in the cache (not checked)."""
    return (root or cache_root()) / digest / name


def install(files: Mapping[str, tuple[str, bytes]], root: Path | None = None) -> list[Path]:
    """Write every FMU that is not in the cache yet.

    Parameters
    ----------
    files : Mapping
        sha256 to (file name, bytes).
    root : Path, optional
        The cache folder (default :func:`cache_root`).

    Returns
    -------
    list of Path
        The cached files, in the mapping's order.

    Raises
    ------
    ValueError
        If some bytes do not have the digest they are keyed by.
    """
    out = []
    for digest, (name, raw) in files.items():
        if hashlib.sha256(raw).hexdigest() != digest:
            raise ValueError(f"FMU {name}: its bytes do not have the sha256 {digest}")
        path = cached_path(digest, name, root)
        if not (path.is_file() and path.stat().st_size == len(raw)):
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{name}.", suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as handle:
                    handle.write(raw)
                os.chmod(tmp, 0o644)
                try:
                    os.link(tmp, path)  # never replaces a copy another process may use
                except FileExistsError:
                    pass
            finally:
                Path(tmp).unlink(missing_ok=True)
        out.append(path)
    return out


class FMUCachePlugin(WorkerPlugin):
    """Puts a study's FMUs into each worker's digest-keyed cache.

    Parameters
    ----------
    files : Mapping
        sha256 to (file name, bytes).
    """

    def __init__(self, files: Mapping[str, tuple[str, bytes]]):
        self.files = dict(files)
        joined = hashlib.sha256("".join(sorted(self.files)).encode()).hexdigest()[:16]
        self.name = f"quadfmu-fmus-{joined}"

    def setup(self, worker=None) -> None:
        """Write the missing FMUs (also called in-process, with ``worker=None``)."""
        install(self.files)

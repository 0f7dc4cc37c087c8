"""The FMUs reach the workers as bytes keyed by their sha256 (no shared filesystem).

:class:`FMUCachePlugin` is a Dask ``WorkerPlugin`` holding the FMU files of a study;
its ``setup`` puts each into ``<cache>/<sha256>/<name>`` (:func:`install`). The cache is
a folder of the worker's user (``$QUADFMU_FMU_CACHE``, else
``$XDG_CACHE_HOME/quadfmu/fmus``, else ``~/.cache/quadfmu/fmus``), so it survives worker
restarts, and the plugin runs again on workers that join or restart later.

**Verified.** A file is trusted only when its content has the sha256 that keys it: a
copy that does not (a flipped byte, a substituted file of the same size, a torn write)
is replaced atomically by the right bytes (``os.replace``: a process that has the old
file open keeps reading its own copy). A worker checks the digest again the first time
a run uses a file (:func:`verified_path`), so a file altered after the set-up fails the
run with :class:`FMUCacheError` instead of being flown.

**Bounded and cleaned.** After an install the cache is pruned (:func:`prune`) to at most
:data:`MAX_BYTES` (``$QUADFMU_FMU_CACHE_MAX_BYTES``), least recently used entries first;
stale temporary files of writes that were cut short go too. An entry is *in use* while
some process holds a shared ``flock`` on its ``.lock`` file: the plugin holds one on
every entry of its study from ``setup`` until ``teardown`` (or its process ends), and
the pruner removes an entry only under an exclusive lock it got without waiting, so it
never removes an entry in use. Entries of the running study are never pruned, even
when they alone exceed the bound.

A file, once verified, is not rewritten: the master's extraction cache (keyed by path,
size and mtime in :func:`orchestrator.cosim.description.extraction.extract_fmu`) then
extracts each FMU once per worker process and reuses it for every later run in that process.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import tempfile
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["MAX_BYTES", "FMUCacheError", "FMUCachePlugin", "cache_root", "cached_path",
           "install", "max_bytes", "prune", "verified_path"]

#: The default bound of the cache, bytes (``$QUADFMU_FMU_CACHE_MAX_BYTES`` overrides it).
MAX_BYTES = 1 << 30
#: A temporary file older than this (s) is a write that was cut short: pruned.
STALE_TMP_S = 3600.0
LOCK = ".lock"


class FMUCacheError(RuntimeError):
    """A cached FMU whose content does not have the sha256 that keys it."""


def cache_root() -> Path:
    """The digest-keyed FMU cache of this user on this machine."""
    env = os.environ.get("QUADFMU_FMU_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "quadfmu" / "fmus"


def max_bytes() -> int:
    """The cache's bound: ``$QUADFMU_FMU_CACHE_MAX_BYTES`` or :data:`MAX_BYTES`.

    Raises
    ------
    ValueError
        When the variable is not an integer >= 0 (naming it).
    """
    text = os.environ.get("QUADFMU_FMU_CACHE_MAX_BYTES")
    if text is None or text == "":
        return MAX_BYTES
    if not (text.isascii() and text.strip().isdigit()):
        raise ValueError(f"QUADFMU_FMU_CACHE_MAX_BYTES = {text!r}: must be an integer >= 0 "
                         "(bytes)")
    return int(text)


def cached_path(digest: str, name: str, root: Path | None = None) -> Path:
    """Where the FMU ``name`` with this sha256 lives in the cache (not checked)."""
    return (root or cache_root()) / digest / name


def _sha256(path: Path) -> str | None:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def _hold(entry: Path):
    """A shared lock on ``entry/.lock`` (the entry is in use while the file stays open).

    Retries when the pruner removed the entry while this process waited for the lock.
    """
    while True:
        entry.mkdir(parents=True, exist_ok=True)
        fd = os.open(entry / LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        fcntl.flock(fd, fcntl.LOCK_SH)
        if os.fstat(fd).st_nlink > 0:  # not removed meanwhile
            os.utime(fd)  # last use, for the pruner's order (the FMU's own mtime stays)
            return fd
        os.close(fd)


def install(files: Mapping[str, tuple[str, bytes]], root: Path | None = None,
            hold: list | None = None) -> list[Path]:
    """Put every FMU into the cache, verified, and prune the cache.

    Parameters
    ----------
    files : Mapping
        sha256 to (file name, bytes).
    root : Path, optional
        The cache folder (default :func:`cache_root`).
    hold : list, optional
        Receives the descriptors of the shared locks that mark the entries in use (the
        caller closes them when done); without it the locks are released on return.

    Returns
    -------
    list of Path
        The cached files, in the mapping's order.

    Raises
    ------
    ValueError
        If some bytes do not have the digest they are keyed by.
    """
    root = root or cache_root()
    out, fds = [], []
    try:
        for digest, (name, raw) in files.items():
            if hashlib.sha256(raw).hexdigest() != digest:
                raise ValueError(f"FMU {name}: its bytes do not have the sha256 {digest}")
            path = cached_path(digest, name, root)
            fds.append(_hold(path.parent))
            if _sha256(path) != digest:  # missing, torn or altered: the right bytes
                fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{name}.", suffix=".tmp")
                try:
                    with os.fdopen(fd, "wb") as handle:
                        handle.write(raw)
                        handle.flush()
                        os.fsync(handle.fileno())
                    os.chmod(tmp, 0o644)
                    os.replace(tmp, path)
                finally:
                    Path(tmp).unlink(missing_ok=True)
            out.append(path)
        prune(root, keep=files.keys())
    finally:
        if hold is None:
            for fd in fds:
                os.close(fd)
        else:
            hold.extend(fds)
    return out


def verified_path(digest: str, name: str, root: Path | None = None) -> str:
    """The cached file of this digest, after checking its content.

    Raises
    ------
    FMUCacheError
        When the file is missing or its sha256 is not ``digest``.
    """
    path = cached_path(digest, name, root)
    got = _sha256(path)
    if got is None:
        raise FMUCacheError(f"{path}: not in this worker's FMU cache (is the quadfmu FMU "
                            "plugin registered?)")
    if got != digest:
        raise FMUCacheError(f"{path}: its content has the sha256 {got}, not the {digest} "
                            "that keys it (the cache was altered after it was verified); "
                            "not flown")
    return str(path)


def _entry_size(entry: Path) -> int:
    total = 0
    for p in entry.iterdir():
        try:
            total += p.stat().st_size
        except OSError:
            pass
    return total


def prune(root: Path | None = None, keep: Iterable[str] = (),
          limit: int | None = None) -> list[str]:
    """Remove stale temporary files, then least recently used entries over ``limit``.

    Parameters
    ----------
    root : Path, optional
        The cache folder (default :func:`cache_root`).
    keep : iterable of str
        Digests never removed (the running study's).
    limit : int, optional
        Bytes (default :func:`max_bytes`).

    Returns
    -------
    list of str
        The digests removed. An entry some process holds a shared lock on is in use and
        stays, whatever the bound.
    """
    root = root or cache_root()
    limit = max_bytes() if limit is None else limit
    keep = set(keep)
    now = time.time()
    entries = []
    try:
        children = list(root.iterdir())
    except OSError:
        return []
    for entry in children:
        if not entry.is_dir() or entry.is_symlink():
            continue
        for p in entry.glob(".*.tmp"):
            try:
                if now - p.stat().st_mtime > STALE_TMP_S:
                    p.unlink()
            except OSError:
                pass
        try:
            used = (entry / LOCK).stat().st_mtime
        except OSError:
            used = 0.0
        entries.append((used, entry.name, entry, _entry_size(entry)))
    total = sum(e[3] for e in entries)
    removed = []
    for _used, digest, entry, size in sorted(entries):
        if total <= limit:
            break
        if digest in keep:
            continue
        try:
            fd = os.open(entry / LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # a process holds it: in use
                continue
            shutil.rmtree(entry, ignore_errors=True)
            total -= size
            removed.append(digest)
        finally:
            os.close(fd)
    return removed


class FMUCachePlugin(WorkerPlugin):
    """Puts a study's FMUs into each worker's digest-keyed cache and marks them in use.

    Parameters
    ----------
    files : Mapping
        sha256 to (file name, bytes).
    """

    def __init__(self, files: Mapping[str, tuple[str, bytes]]):
        self.files = dict(files)
        joined = hashlib.sha256("".join(sorted(self.files)).encode()).hexdigest()[:16]
        self.name = f"quadfmu-fmus-{joined}"
        self._held: list = []

    def __getstate__(self):
        return {"files": self.files, "name": self.name}

    def __setstate__(self, state):
        self.files, self.name, self._held = state["files"], state["name"], []

    def setup(self, worker=None) -> None:
        """Install and verify the FMUs, holding their entries (also called in-process,
        with ``worker=None``)."""
        self.teardown(worker)
        install(self.files, hold=self._held)

    def teardown(self, worker=None) -> None:
        """Release the entries (the pruner may then remove them)."""
        held, self._held = self._held, []
        for fd in held:
            try:
                os.close(fd)
            except OSError:
                pass

"""Output files: atomic writes, streams and appends that never write through a link,
and the one-writer lock of an output folder (docs/cosim.md, Output files).

* :func:`atomic_write_with` and its wrappers: a temporary file in the destination folder,
  flushed, then ``os.replace``, so a reader (or an interrupted run) never sees half a
  file. ``os.replace`` replaces the directory entry: a symbolic or hard link planted at
  the destination is replaced, the file it points to is left alone.
* :func:`open_replacing`: a file written as it goes (``result.csv``): a fresh file made
  beside the destination and moved over it at once, before the first byte, so a link
  planted there is replaced, never followed, and the stream goes on into the new file.
* :func:`open_append`: appends to an existing file (a study's journal) with
  ``O_NOFOLLOW``; a symbolic link, or a file with other hard links, is refused.
* :class:`OutputLock`: one writer per output folder (``flock`` on ``DIR/.quadfmu.lock``,
  released by the kernel when its process dies).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO


def atomic_write_with(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(handle)`` on a binary temporary file, then move it to ``path``."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    handle = tempfile.NamedTemporaryFile(
        "wb", dir=folder, prefix=f".{path.name}.", suffix=".tmp", delete=False
    )
    try:
        with handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(handle.name, 0o644)  # a temporary file is created 0600
        os.replace(handle.name, path)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise
    return path


def open_replacing(path: str | os.PathLike):
    """A new, empty file at ``path`` for writing (binary, unbuffered), put there atomically.

    A temporary file is made in the destination folder (``O_EXCL``: never an existing
    file or a link) and moved over ``path`` at once: whatever was at ``path`` (an older
    file, a symbolic or hard link to a file elsewhere) is replaced, and the file it
    pointed to is not touched. The handle then writes into the new file, which readers
    see under ``path`` as it grows. The file is 0644.

    Raises
    ------
    OSError
        When the folder cannot hold the file (``filename`` is ``path``).
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        os.close(fd)
        Path(tmp).unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from exc
    return os.fdopen(fd, "wb", buffering=0)


def open_append(path: str | os.PathLike, encoding: str = "utf-8"):
    """Open an existing text file to append to it, never through a link.

    ``O_NOFOLLOW`` refuses a symbolic link as the last part of ``path``, and a file with
    more than one hard link is refused too (appending would change the other name's
    file).

    Raises
    ------
    OSError
        ``ELOOP`` for a link, naming ``path``; or the system's reason.
    """
    path = Path(path)
    flags = os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OSError(errno.ELOOP, "a symbolic link: quadfmu does not write through "
                          "links (remove it)", str(path)) from None
        raise
    if os.fstat(fd).st_nlink > 1:
        os.close(fd)
        raise OSError(errno.EMLINK, "a file with other hard links: quadfmu does not write "
                      "through links (remove it)", str(path))
    return os.fdopen(fd, "a", newline="", encoding=encoding)


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write bytes, or text as UTF-8 with ``\\n`` line ends, atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    return atomic_write_with(path, lambda h: h.write(raw))


def json_default(obj):
    """``json.dumps(default=...)`` for numpy values: scalars as Python numbers, arrays as lists.

    The one JSON encoder of the project's numpy results (``metrics.json``, summaries).
    """
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def atomic_write_json(path: str | os.PathLike, obj, **kw) -> Path:
    """JSON (indent 2, sorted keys unless told otherwise, trailing newline), atomically.

    numpy values are written as Python numbers and lists (:func:`json_default`)."""
    kw.setdefault("indent", 2)
    kw.setdefault("sort_keys", True)
    kw.setdefault("default", json_default)
    return atomic_write(path, json.dumps(obj, **kw) + "\n")


def atomic_save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically (format from the suffix, e.g. ``.png``)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    return atomic_write_with(path, lambda h: fig.savefig(h, format=fmt, dpi=dpi))


#: Name of the lock file in an output folder (:class:`OutputLock`).
LOCK_NAME = ".quadfmu.lock"


class OutputBusy(Exception):
    """Another live process writes into the output folder (its message names both)."""


class OutputLock:
    """One writer per output folder: an exclusive ``flock`` on ``DIR/.quadfmu.lock``.

    Taken with :meth:`acquire` (or as a context manager), it refuses at once, never
    waits, when another process holds the folder, naming the folder, that process's
    pid, host, verb and start time (written into the lock file). The kernel releases a
    ``flock`` when its process dies, however it dies, so a killed run leaves no stale
    lock; :meth:`release` also removes the file. A folder the lock had to create is
    removed again on release when it is still empty (a refused command leaves nothing
    behind). The descriptor is not inherited by child processes.

    Parameters
    ----------
    folder : str or PathLike
        The output folder (``--out``); it may be a symbolic link to a folder.
    verb : str
        What writes there (``"simulate"``, ``"sweep"``), for the message of a second one.
    """

    def __init__(self, folder: str | os.PathLike, verb: str):
        self.folder = Path(folder)
        self.verb = verb
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None
        self._created = False

    def acquire(self) -> OutputLock:
        """Take the lock.

        Raises
        ------
        OutputBusy
            When a live process holds it.
        OSError
            When the folder cannot be made or the lock file cannot be opened.
        """
        if self._fd is not None:
            return self
        if not self.folder.is_dir():
            self.folder.mkdir(parents=True, exist_ok=True)
            self._created = True
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                         0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 4096).decode("utf-8", "replace").strip()
                os.close(fd)
                self._drop_folder()
                raise OutputBusy(self._busy_message(holder)) from None
            except BaseException:
                os.close(fd)
                raise
            try:  # the file may have been removed by its last holder meanwhile: retry
                same = os.path.samestat(os.fstat(fd), os.stat(self.path, follow_symlinks=False))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        started = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}: quadfmu {self.verb}, "
                     f"started {started}\n".encode())
        self._fd = fd
        return self

    def _busy_message(self, holder: str) -> str:
        who = holder or "another process (it has not said which yet)"
        return (f"--out {self.folder}: the folder is in use by {who}; one writer per "
                f"output folder: wait for it to end, or give another --out (the lock is "
                f"{self.path}, released when that process ends)")

    def _drop_folder(self) -> None:
        if self._created:
            try:
                self.folder.rmdir()  # only if still empty
            except OSError:
                pass
            self._created = False

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        except OSError:
            pass
        os.close(fd)  # closing releases the flock
        self._drop_folder()

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc_info) -> None:
        self.release()

"""Atomic file writes: a temporary file in the destination folder, flushed, then
``os.replace``, so a reader (or an interrupted run) never sees half a file."""

from __future__ import annotations

import json
import os
import tempfile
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

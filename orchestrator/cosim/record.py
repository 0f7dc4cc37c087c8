"""Writing and reading a run's record (the master's structured array).

Files are written atomically: to a temporary file in the destination folder, flushed
and fsynced, then moved over the destination with :func:`os.replace`, so a reader never
sees half a file and an interrupted write leaves the old file intact.

CSV
    A header line with the field names (``time,plant.x,...``), then one line per row,
    comma-separated, each value written with ``%.17g`` (reads back bit for bit). **NaN
    is written as an empty field** (the interval columns of the last row, docs/timing.md, The
    record:
    "empty (NaN)"); ``inf`` and ``-inf`` are written as such. :func:`read_csv` reads
    empty fields, ``nan`` and ``NaN`` as NaN.
NPZ
    ``numpy.savez`` of one array ``record`` (the structured array itself) and, when
    given, ``metadata`` (a JSON string).
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write_with, open_replacing

__all__ = ["CSVStream", "StreamWriteError", "read_csv", "read_npz", "shift_interval_columns",
           "to_2d", "write_csv", "write_npz"]

_EMPTY_FIELD = re.compile(r"(?<=,)(?=,|$)|^(?=,)|^$", re.MULTILINE)


def shift_interval_columns(rows: np.ndarray, columns: np.ndarray) -> None:
    """Move the interval columns of a record up one row, in place; the last row gets NaN.

    During a run, row k is taken before step k, so its interval columns hold what
    describes the previous interval; after the shift row k holds what describes
    [t_k, t_{k+1}), and the last row (no interval after it) holds NaN there.

    Parameters
    ----------
    rows : numpy.ndarray
        2-D float64 array (rows, columns).
    columns : numpy.ndarray
        Indices of the interval columns.
    """
    if len(rows) and len(columns):
        rows[:-1, columns] = rows[1:, columns]
        rows[-1, columns] = np.nan


def to_2d(result: np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
    """Split a structured float array into its field names and a (rows, fields) array.

    Parameters
    ----------
    result : numpy.ndarray
        1-D structured array of float64 fields.

    Returns
    -------
    names : tuple of str
    values : numpy.ndarray
        float64, shape (len(result), len(names)); a copy.
    """
    names = result.dtype.names
    if names is None or result.ndim != 1:
        raise ValueError("expected a 1-D structured array")
    values = np.empty((result.shape[0], len(names)), dtype=np.float64)
    for j, name in enumerate(names):
        values[:, j] = result[name]
    return tuple(names), values


def _from_2d(names: tuple[str, ...], values: np.ndarray) -> np.ndarray:
    dtype = np.dtype([(n, np.float64) for n in names])
    values = np.ascontiguousarray(values, dtype=np.float64).reshape(-1, len(names))
    return values.view(dtype).reshape(values.shape[0])


def _is_float_record(result: np.ndarray) -> bool:
    return all(result.dtype[n] == np.float64 for n in result.dtype.names)


def _format_column(column: np.ndarray) -> list[str]:
    kind = column.dtype.kind
    if kind == "f":
        return ["" if np.isnan(v) else f"{v:.17g}" for v in column.tolist()]
    if kind == "b":
        return ["1" if v else "0" for v in column.tolist()]
    if kind in "iu":
        return [str(v) for v in column.tolist()]
    return [str(v) for v in column.tolist()]


def write_csv(result: np.ndarray, path: str | os.PathLike) -> Path:
    """Write a record as CSV (header, ``%.17g``, NaN as an empty field), atomically.

    Integer and Enumeration columns are written as integers, Boolean as 1 and 0, String
    columns as text, quoted where needed (the :mod:`csv` module's rules).

    Parameters
    ----------
    result : numpy.ndarray
        Structured record from :func:`orchestrator.cosim.master.run`.
    path : str or PathLike

    Returns
    -------
    Path
    """
    names = result.dtype.names
    if names is None or result.ndim != 1:
        raise ValueError("expected a 1-D structured array")
    header = _header(names).encode("utf-8")

    def write(handle) -> None:
        handle.write(header)
        for _, data in _pieces(result):
            handle.write(data)

    return atomic_write_with(path, write)


def _header(names) -> str:
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerow(names)
    return text.getvalue()


def _typed_lines(result: np.ndarray) -> str:
    columns = [_format_column(result[name]) for name in result.dtype.names]
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerows(zip(*columns, strict=True))
    return text.getvalue()


#: Rows formatted at a time. The text of a few dozen rows is a small allocation that the
#: C heap reuses; formatting a whole 4096-row chunk (4 MB of text, then its copies) made
#: the heap of a long run grow by about 1 kB per row that was never given back
#: (docs/cosim.md, Streaming). Measured: 64-row pieces are also slightly faster.
_PIECE = 64


def _lines(result: np.ndarray) -> str:
    """The CSV lines of a few rows, formatted as :func:`write_csv` formats them."""
    if not _is_float_record(result):
        return _typed_lines(result)
    _, values = to_2d(result)
    if not values.size:
        return ""
    text = io.StringIO()
    np.savetxt(text, values, fmt="%.17g", delimiter=",")
    return text.getvalue().replace("nan", "")  # %.17g writes every NaN as 'nan'


def _pieces(result: np.ndarray):
    """``(rows, UTF-8 CSV lines)`` of ``result``, :data:`_PIECE` rows at a time."""
    for i in range(0, len(result), _PIECE):
        piece = result[i:i + _PIECE]
        yield len(piece), _lines(piece).encode("utf-8")


class StreamWriteError(OSError):
    """A write of :class:`CSVStream` that the system refused (a full disk, a file size
    limit): the system's errno and reason, the file, and where the file stops.

    Attributes
    ----------
    filename : str
        The stream's file.
    time : float or None
        ``time`` of the first row that could not be written (the file ends before it).
    rows : int
        Rows the file holds, whole.
    """

    def __init__(self, exc: OSError, path: Path, time: float | None, rows: int):
        super().__init__(exc.errno, exc.strerror or str(exc), str(path))
        self.time = time
        self.rows = rows


class CSVStream:
    """Write a record to CSV chunk by chunk as a run goes (same format as :func:`write_csv`).

    The header is written when the stream is opened; each :meth:`write` appends whole
    lines, a few dozen rows at a time, straight to the file (no buffer), so the file holds
    complete, parseable rows whenever Python code runs (a signal handler too). Memory is
    a few rows' text. A write that fails (a full disk, a file size limit) cuts the file
    back to the end of the last piece of rows written whole, then raises
    :class:`StreamWriteError` (the file, and the time of the first row not written): the
    file keeps the :attr:`rows` rows counted and nothing else, and every later write
    raises the same error without writing (a retry would append rows out of order).

    Parameters
    ----------
    path : str or PathLike
    names : sequence of str
        The record's field names (``time`` first).
    """

    def __init__(self, path: str | os.PathLike, names):
        self.path = Path(path)
        self.names = tuple(names)
        self.rows = 0
        self.failed: StreamWriteError | None = None
        self._handle = open_replacing(self.path)  # a link there is replaced, not followed
        self._whole = 0  # bytes of the header and of the rows written whole
        self._append(_header(self.names).encode("utf-8"))
        self._whole = self._handle.tell()

    def write(self, chunk: np.ndarray) -> None:
        """Append the rows of a structured chunk (its fields the stream's names)."""
        if chunk.dtype.names != self.names:
            raise ValueError(f"{self.path}: chunk fields differ from the header")
        if self.failed is not None:  # the file ends at the rows before the failure
            raise self.failed
        first = 0  # index in the chunk of the piece's first row
        for rows, data in _pieces(chunk):
            try:
                self._append(data)
            except OSError as exc:
                time = float(chunk["time"][first]) if "time" in self.names else None
                self.failed = StreamWriteError(exc, self.path, time, self.rows)
                raise self.failed from exc
            self._whole = self._handle.tell()
            self.rows += rows
            first += rows

    __call__ = write

    def _append(self, data: bytes) -> None:
        view = memoryview(data)
        try:
            while view:
                view = view[self._handle.write(view):]
        except OSError:
            try:  # a device file (/dev/full) cannot be cut: the error stays the write's
                os.ftruncate(self._handle.fileno(), self._whole)
                self._handle.seek(self._whole)
            except OSError:
                pass
            raise

    def close(self) -> Path:
        """fsync and close (idempotent); the file is readable as it stands."""
        handle = self._handle
        if not handle.closed:
            try:
                os.fsync(handle.fileno())
            except OSError:  # the rows are in the file; a device that cannot sync
                pass
            handle.close()  # the file was made 0644 (open_replacing): no chmod by name
        return self.path

    def __enter__(self) -> CSVStream:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def read_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` back into a structured array.

    Empty fields, ``nan`` and ``NaN`` read as NaN. A file of numbers reads as float64
    columns; a column holding text (a String output) reads as a unicode column.
    """
    text = Path(path).read_text(encoding="utf-8")
    if text.startswith('"') or '"' in text.partition("\n")[0]:  # quoted names (csv rules)
        buffer = io.StringIO(text)
        names = tuple(next(csv.reader(buffer), ()))
        body = text[buffer.tell():]
    else:
        header, _, body = text.partition("\n")
        names = tuple(header.strip().split(","))
    if not names or names == ("",):
        raise ValueError(f"{path}: no header")
    lines = body[:-1] if body.endswith("\n") else body
    if not lines and len(names) > 1:
        return _from_2d(names, np.empty((0, len(names))))
    try:
        values = np.loadtxt(io.StringIO(_EMPTY_FIELD.sub("nan", lines)), delimiter=",",
                            dtype=np.float64, ndmin=2)
    except ValueError:
        return _read_typed_csv(text, path)
    if values.shape[1] != len(names):
        raise ValueError(f"{path}: {values.shape[1]} columns for {len(names)} names")
    return _from_2d(names, values)


def _read_typed_csv(text: str, path) -> np.ndarray:
    rows = list(csv.reader(io.StringIO(text)))
    names, rows = tuple(rows[0]), rows[1:]
    columns = []
    for j in range(len(names)):
        cells = [row[j] for row in rows]
        try:
            columns.append(np.array([float(c) if c else np.nan for c in cells]))
        except ValueError:
            columns.append(np.array(cells, dtype=str))
    out = np.empty(len(rows), dtype=[(n, c.dtype) for n, c in zip(names, columns, strict=True)])
    for name, column in zip(names, columns, strict=True):
        out[name] = column
    return out


def write_npz(
    result: np.ndarray, path: str | os.PathLike, metadata: Mapping[str, object] | None = None
) -> Path:
    """Write a record (and optional JSON-serialisable metadata) as ``.npz``, atomically.

    Returns
    -------
    Path
    """
    arrays = {"record": np.ascontiguousarray(result)}
    if metadata is not None:
        arrays["metadata"] = np.array(json.dumps(dict(metadata), sort_keys=True))
    return atomic_write_with(path, lambda handle: np.savez(handle, **arrays))


def read_npz(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """Read a file written by :func:`write_npz`.

    Returns
    -------
    record : numpy.ndarray
    metadata : dict
        Empty when none was written.
    """
    with np.load(path, allow_pickle=False) as data:
        record = data["record"]
        metadata = json.loads(str(data["metadata"])) if "metadata" in data.files else {}
    return record, metadata

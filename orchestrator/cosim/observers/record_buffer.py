"""The record of a run, kept in chunks as the steps go (docs/cosim.md, Record: rows and columns).

The step loop copies row k (the exchanged values at t_k) into a preallocated float64
block of :data:`CHUNK_ROWS` rows plus one carried over; a full block becomes a chunk of
the structured record (the interval columns shifted one row up: they describe
[t_k, t_{k+1}) and are read after step k) and goes to the sink, and is kept when the
whole record is kept. The memory and disk checks made before a run live here too.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable

import numpy as np

from orchestrator.cosim.system.checks import CheckedAssembly
from orchestrator.cosim.system.errors import AssemblyError

__all__ = ["CHUNK_ROWS", "RecordBuffer", "SinkFailure", "check_record_fits", "csv_bytes",
           "record_bytes", "record_dtype"]

#: Rows per chunk of the record: the step loop fills a preallocated buffer of this many
#: rows (plus one carried over), which is handed to the sink when full.
CHUNK_ROWS = 4096


class SinkFailure(Exception):
    """The sink raised on the chunk whose first row is at ``time``."""

    def __init__(self, exc: Exception, time: float):
        super().__init__(str(exc))
        self.exc = exc
        self.time = time


def record_dtype(checked: CheckedAssembly, string_width: int = 1) -> np.dtype:
    """The structured dtype of a run's record: ``time`` then ``component.output``.

    Real outputs are float64, Integer and Enumeration int32, Boolean bool, String
    fixed-width unicode of ``string_width`` characters.
    """
    fields = [("time", np.float64)]
    for comp, out in checked.columns:
        kind = checked.type_of(comp, out)
        dtype = DTYPES.get(kind, np.dtype(f"U{max(string_width, 1)}"))
        fields.append((f"{comp}.{out}", dtype))
    return np.dtype(fields)


#: FMI type to the record's column dtype (String: fixed-width unicode, sized per chunk).
DTYPES = {"Real": np.dtype(np.float64), "Integer": np.dtype(np.int32),
          "Enumeration": np.dtype(np.int32), "Boolean": np.dtype(np.bool_)}


class RecordBuffer:
    """The rows of one run: the block the step loop fills, the chunks handed on.

    Parameters
    ----------
    checked : CheckedAssembly
    index, typed_index : Mapping[(component, output), int]
        Where each Real output sits in the exchange buffer ``values`` and each typed
        output in the list ``typed_values``.
    values : numpy.ndarray
    typed_values : list
    sink : callable, optional
        Called with each chunk (see :func:`orchestrator.cosim.execution.execute`).
    keep : bool
        Keep the chunks (:meth:`result`).

    Attributes
    ----------
    rec : numpy.ndarray
        The block, rows ``base`` ... ``base + block``; column 0 is time (filled at emit).
    rec_index : numpy.ndarray
        Positions in ``values`` of the Real columns, in record order (the step loop
        copies ``values.take(rec_index)`` into ``rec[k - base, 1:]``).
    base, block : int
    emitted : int
        Rows handed on so far.
    """

    def __init__(self, checked: CheckedAssembly, index, typed_index, values: np.ndarray,
                 typed_values: list, sink: Callable[[np.ndarray], None] | None = None,
                 keep: bool = True):
        self.checked = checked
        self.values = values
        self.typed_values = typed_values
        real = [c for c in checked.columns if checked.type_of(*c) == "Real"]
        typed = [c for c in checked.columns if checked.type_of(*c) != "Real"]
        self.rec_index = np.array([index[c] for c in real], dtype=np.intp)
        self.typed_rec_index = tuple(typed_index[c] for c in typed)
        self.interval_cols = np.array(
            [1 + j for j, c in enumerate(real) if checked.is_interval(*c)], dtype=np.intp
        )
        self.block = min(CHUNK_ROWS, checked.n_steps)
        # rows base ... base + block (one carried over: its interval values come later)
        self.rec = np.empty((self.block + 1, 1 + len(real)), dtype=np.float64)
        self.base = 0
        self.typed_rows: list | None = [] if typed else None
        self.real_columns = tuple(f"{c}.{o}" for c, o in real)
        self.typed_columns = tuple(f"{c}.{o}" for c, o in typed)
        self.dtype = record_dtype(checked)
        self.sink = sink
        self.keep = keep
        self.chunks: list[np.ndarray] = []
        self.emitted = 0

    def typed_row(self) -> Callable[[], None] | None:
        """The call that appends the typed columns of a row (None without any)."""
        return self.take_typed_row if self.typed_rows is not None else None

    def take_row(self, k: int) -> None:
        """Row k of the record from the current values (outside the hot loop)."""
        self.values.take(self.rec_index, None, self.rec[k - self.base, 1:], "clip")
        if self.typed_rows is not None:
            self.take_typed_row()

    def take_typed_row(self) -> None:
        """Append the typed columns' current values to :attr:`typed_rows`."""
        values = self.typed_values
        self.typed_rows.append([values[j] for j in self.typed_rec_index])

    def flush(self, rows: int) -> None:
        """Hand rows base ... rows-2 to the sink (their interval values are known) and
        carry row rows-1 over to the start of the buffer."""
        fill = rows - self.base
        if fill < 2:
            return
        self._emit(fill - 1, last=False)
        self.rec[0] = self.rec[fill - 1]
        if self.typed_rows is not None:
            del self.typed_rows[:fill - 1]
        self.base = rows - 1

    def finish(self, rows: int) -> None:
        """Hand the rows left (up to rows-1; the last row's interval columns NaN)."""
        fill = rows - self.base
        if fill > 0:
            self._emit(fill, last=True)
            self.base = rows
            if self.typed_rows is not None:
                self.typed_rows.clear()

    def finish_after_failure(self, rows: int) -> np.ndarray:
        """Hand the rows left to the sink (or, if the sink fails, keep them only) and
        return the record (a failed run's)."""
        try:
            self.finish(rows)
        except Exception:
            self.sink = None
            self.finish(rows)
        return self.result()

    def _emit(self, n: int, last: bool) -> None:
        checked = self.checked
        rec = self.rec[:n].copy()
        rec[:, 0] = checked.t_start + np.arange(self.base, self.base + n,
                                                dtype=np.float64) * checked.step
        ic = self.interval_cols
        if len(ic):
            rec[:n - 1, ic] = self.rec[1:n, ic]
            rec[n - 1, ic] = np.nan if last else self.rec[n, ic]
        if self.typed_rows is None:
            chunk = rec.view(self.dtype).reshape(n)
        else:
            chunk = self._typed_chunk(rec, self.typed_rows[:n])
        self.emitted += n
        if self.sink is not None:
            try:
                self.sink(chunk)
            except Exception as exc:  # a full disk, a closed file: not the FMUs' doing
                at = getattr(exc, "time", None)  # a CSVStream says which row it stopped at
                raise SinkFailure(exc, float(chunk["time"][0]) if at is None else at) from exc
        if self.keep:
            self.chunks.append(chunk)

    def result(self) -> np.ndarray:
        """The rows handed so far, as one structured array (empty when not kept)."""
        if not self.keep or not self.chunks:
            return np.empty(0, dtype=self.dtype)
        if len(self.chunks) == 1:
            return self.chunks[0]
        if self.typed_rows is not None:
            width = max(max((c.dtype[n].itemsize // 4 for n in self.typed_columns
                             if c.dtype[n].kind == "U"), default=1) for c in self.chunks)
            dtype = record_dtype(self.checked, width)
            return np.concatenate([c.astype(dtype) for c in self.chunks])
        return np.concatenate(self.chunks)

    def _typed_chunk(self, rec: np.ndarray, typed: list) -> np.ndarray:
        rows = len(rec)
        strings = [len(v) for row in typed for v in row if isinstance(v, str)]
        dtype = record_dtype(self.checked, max(strings, default=1))
        out = np.empty(rows, dtype=dtype)
        out["time"] = rec[:, 0]
        for j, name in enumerate(self.real_columns, start=1):
            out[name] = rec[:, j]
        for j, name in enumerate(self.typed_columns):
            out[name] = [row[j] for row in typed]
        return out


def record_bytes(checked: CheckedAssembly) -> int:
    """Bytes of a run's record held in memory (float64 and int32 columns; strings count
    8 bytes)."""
    width = sum(8 if checked.type_of(*c) not in ("Integer", "Enumeration", "Boolean")
                else 4 for c in checked.columns) + 8
    return width * (checked.n_steps + 1)


def csv_bytes(checked: CheckedAssembly) -> int:
    """An upper estimate of ``result.csv``'s size: 25 bytes a value (``%.17g`` and a
    comma), plus the header."""
    header = sum(len(f"{c}.{o}") + 1 for c, o in checked.columns) + 5
    return header + 25 * (len(checked.columns) + 1) * (checked.n_steps + 1)


def available_memory() -> int | None:
    """Bytes of physical memory available now (None where the system does not say)."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_record_fits(checked: CheckedAssembly, folder: str | os.PathLike | None = None,
                      keep: bool = True) -> None:
    """Refuse, before anything is instantiated, a run whose record would not fit.

    Parameters
    ----------
    checked : CheckedAssembly
    folder : str or PathLike, optional
        Where ``result.csv`` is streamed: its estimate (:func:`csv_bytes`) must fit on
        that file system's free space.
    keep : bool
        Whether the whole record is kept in memory (:func:`record_bytes` must fit in the
        memory available).

    Raises
    ------
    AssemblyError
        With the estimate, the room there is and the rule.
    """
    rows, cols = checked.n_steps + 1, len(checked.columns) + 1
    span = f"{checked.t_end - checked.t_start!r} s at step {checked.step!r} s"
    if folder is not None:
        need = csv_bytes(checked)
        free = shutil.disk_usage(folder).free
        if need > free:
            raise AssemblyError(
                f"the run ({span}: {rows} rows x {cols} columns) would write about "
                f"{_gib(need)} of result.csv, more than the {_gib(free)} free on {folder}; "
                "a run's record must fit on its output folder: shorten t_end, record fewer "
                "signals or write elsewhere")
    if keep:
        need = record_bytes(checked)
        avail = available_memory()
        if avail is not None and need > avail:
            raise AssemblyError(
                f"the run ({span}: {rows} rows x {cols} columns) would hold a record of "
                f"{_gib(need)} in memory, more than the {_gib(avail)} available; the "
                "in-memory record must fit in memory: stream it (execute(..., sink=..., "
                "keep=False); quadfmu simulate does), shorten t_end or record fewer signals")


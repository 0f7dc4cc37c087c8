"""runs.csv (the journal, one row flushed per finished run) and runs.parquet.

Floats are written with ``repr`` (shortest round trip), so a row read back from the
journal equals the row written, bit for bit. Rows of the final files are sorted by
draw, then by the variants' order in the study.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

from orchestrator.cosim.files import atomic_write, atomic_write_with, open_append
from orchestrator.study.sweep.model import METRICS
from orchestrator.study.sweep.plan import Plan

__all__ = ["Journal", "JournalError", "columns", "read_journal", "read_rows", "sort_rows",
           "write_final"]

#: Columns that hold text; every other column is a number.
TEXT = ("run_id", "variant", "status", "reason", "worker", "host")
MACHINE = ("wall_s", "worker", "host")


def columns(plan: Plan) -> list[str]:
    """Every column of a row, in order."""
    return ["run_id", "draw", "variant", *plan.columns, *METRICS, "status", "reason",
            *MACHINE]


def _cell(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return "" if value is None else str(value)


def _parse(name: str, text: str):
    if name in TEXT:
        return text
    try:
        return int(text)
    except ValueError:
        return float(text)


def normalise(row: dict) -> dict:
    """Metrics as floats (an int count and a NaN share one column type)."""
    out = dict(row)
    for k in METRICS:
        if k in out and out[k] is not None:
            out[k] = float(out[k])
    return out


class Journal:
    """Appends rows to runs.csv, flushing each one.

    Parameters
    ----------
    path : Path
    names : sequence of str
        The columns (:func:`columns`).
    rows : iterable of dict
        Rows already finished (a resume): the file is rewritten with them first.
    """

    def __init__(self, path: Path, names: Sequence[str], rows: Iterable[dict] = ()):
        self.path = Path(path)
        self.names = list(names)
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.names)
        for row in rows:
            writer.writerow([_cell(row.get(n)) for n in self.names])
        atomic_write(self.path, buf.getvalue())
        self._handle = open_append(self.path)  # never through a link (docs/cosim.md)
        self._writer = csv.writer(self._handle, lineterminator="\n")

    def write(self, row: dict) -> None:
        """Append one row and flush it."""
        self._writer.writerow([_cell(row.get(n)) for n in self.names])
        self._handle.flush()

    def close(self) -> None:
        if not self._handle.closed:
            self._handle.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_rows(path: Path, names: Sequence[str] | None = None) -> list[dict]:
    """The complete rows of a runs.csv (a torn last line is dropped).

    Parameters
    ----------
    path : Path
    names : sequence of str, optional
        The expected columns; a file with others yields no rows.
    """
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or (names is not None and list(header) != list(names)):
            return []
        rows = []
        for cells in reader:
            if len(cells) != len(header) or cells[-1] == "" or cells[-2] == "":
                continue  # torn (a run interrupted mid-write)
            try:
                rows.append({n: _parse(n, c) for n, c in zip(header, cells, strict=True)})
            except ValueError:
                continue
    return rows


class JournalError(ValueError):
    """A runs.csv that ``--resume`` or ``--replay`` cannot read as this study's journal."""


def read_journal(path: Path, names: Sequence[str], known=None) -> list[dict]:
    """The finished rows of a study's runs.csv, read strictly (for ``--resume``).

    Only the last line may be torn (a run interrupted while its row was written: it has
    no final newline, or too few cells): it is dropped, and that run flies again. Every
    other problem ends the resume before anything is written, naming the file and the
    line: a file that is not UTF-8, a header that is not the study's columns (every
    finished row would otherwise be lost), a field longer than csv's limit, a row with
    the wrong number of cells or a cell that is not a number where one belongs, a run
    id the study does not have (``known(run_id)`` False).

    Raises
    ------
    JournalError
    """
    path = Path(path)
    if not path.exists():
        return []
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise JournalError(f"{path}: not UTF-8 (byte {e.start} is {e.object[e.start]:#04x}); "
                           "not a journal quadfmu wrote") from None
    except OSError as e:
        raise JournalError(f"{path}: cannot read it ({e.strerror or e})") from None
    torn = bool(text) and not text.endswith("\n")  # the last row was cut short
    n_lines = text.count("\n") + torn
    reader = csv.reader(io.StringIO(text, newline=""))
    rows = []
    try:
        header = next(reader, None)
        if header is None:
            return []
        if list(header) != list(names):
            diff = next((f"column {i + 1} is {a!r}, the study's is {b!r}"
                         for i, (a, b) in enumerate(zip(header, names, strict=False)) if a != b),
                        f"{len(header)} columns, the study has {len(names)}")
            raise JournalError(f"{path}: its header is not this study's columns ({diff}); "
                               "its rows cannot be kept")
        for cells in reader:
            if torn and reader.line_num >= n_lines:
                break  # the torn last row: that run flies again
            if len(cells) != len(header) or cells[-1] == "" or cells[-2] == "":
                raise JournalError(f"{path}: line {reader.line_num} has {len(cells)} cells "
                                   f"(the header {len(header)}, the last two filled)")
            try:
                row = {n: _parse(n, c) for n, c in zip(header, cells, strict=True)}
            except ValueError:
                raise JournalError(f"{path}: line {reader.line_num}: a cell is not a "
                                   "number where the header needs one") from None
            if known is not None and not known(row["run_id"]):
                raise JournalError(f"{path}: line {reader.line_num}: run id "
                                   f"{row['run_id']!r} is not a run of this study")
            rows.append(row)
    except csv.Error as e:
        raise JournalError(f"{path}: line {reader.line_num}: {e}") from None
    return rows


def sort_rows(rows: Iterable[dict], variants: Sequence[str]) -> list[dict]:
    """Rows sorted by draw, then by the variants' order; one row per run id (the last)."""
    order = {v: i for i, v in enumerate(variants)}
    unique = {r["run_id"]: r for r in rows}
    return sorted(unique.values(), key=lambda r: (r["draw"], order.get(r["variant"], 1 << 30)))


def write_final(rows: Sequence[dict], names: Sequence[str], out: Path) -> None:
    """runs.csv (sorted, rewritten) and runs.parquet."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(names))
    for row in rows:
        writer.writerow([_cell(row.get(n)) for n in names])
    atomic_write(out / "runs.csv", buf.getvalue())
    data = {}
    for n in names:
        values = [row.get(n) for row in rows]
        if n in TEXT:
            data[n] = pa.array([("" if v is None else str(v)) for v in values], pa.string())
        elif n == "draw" or all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            data[n] = pa.array(values, pa.int64())
        else:
            data[n] = pa.array([math.nan if v is None else float(v) for v in values],
                               pa.float64())
    table = pa.table(data)
    atomic_write_with(out / "runs.parquet", lambda h: pq.write_table(table, h))

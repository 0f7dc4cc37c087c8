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

from orchestrator.cosim.files import atomic_write, atomic_write_with
from orchestrator.study.sweep.model import METRICS
from orchestrator.study.sweep.plan import Plan

__all__ = ["Journal", "columns", "read_rows", "sort_rows", "write_final"]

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
        self._handle = self.path.open("a", newline="", encoding="utf-8")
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

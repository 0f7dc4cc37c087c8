"""Memory of long runs (docs/cosim.md, Streaming and memory).

What used to grow with a run's length, each held here:

* the CSV text: formatting a whole 4096-row chunk at once made the C heap grow by
  about 1 kB per row written, never given back (a 1,000 s run peaked at 331 MB); the
  stream now formats a few dozen rows at a time;
* the report's record: kept once, in an array allocated before the run and capped at
  ``orchestrator.study.simulate.REPORT_BUDGET``, instead of a list of chunks
  concatenated (twice the memory);
* the figures: every curve is drawn through an envelope of at most ``2 * PLOT_BINS``
  points, and each figure is collected as soon as it is written.

The peak of a whole run is measured by ``python bench/bench_memory.py run 1000`` (a
benchmark, not a test); the slow test below bounds a 150 s run, whose report is already
thinned (every 2nd row), by :data:`PEAK_150S_MB`, a bound the CSV regression breaks
(the issue's budget was 300 MB, which a 150 s run meets with the regression too).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from orchestrator.cosim import master, record
from orchestrator.study import report, simulate

REPO = Path(__file__).resolve().parents[2]
HAVE_FMUS = (REPO / "fmus" / "QuadrotorPlant.fmu").exists()


def _float_record(n: int, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rec = np.zeros(n, dtype=[("time", "f8")] + [(f"c.y{i}", "f8") for i in range(5)])
    rec["time"] = np.arange(n) * 1e-3
    for i in range(5):
        rec[f"c.y{i}"] = rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, size=n)
    rec["c.y2"][::17] = np.nan
    rec["c.y3"][5] = np.inf
    return rec


def test_csv_in_pieces_is_the_csv_of_one_piece(tmp_path):
    """write_csv and CSVStream (chunks of 333 rows, 64-row pieces) give the bytes the
    former whole-record formatting gave (header, %.17g, NaN as an empty field)."""
    rec = _float_record(1000)
    whole = ("time,c.y0,c.y1,c.y2,c.y3,c.y4\n" + record._lines(rec)).encode()
    assert record._PIECE < 333 < len(rec)
    record.write_csv(rec, tmp_path / "w.csv")
    with record.CSVStream(tmp_path / "s.csv", rec.dtype.names) as stream:
        for i in range(0, len(rec), 333):
            stream.write(rec[i:i + 333])
    assert (tmp_path / "w.csv").read_bytes() == whole
    assert (tmp_path / "s.csv").read_bytes() == whole
    back = record.read_csv(tmp_path / "s.csv")
    for name in rec.dtype.names:
        assert_array_equal(back[name], rec[name])


def test_typed_csv_in_pieces(tmp_path):
    n = 200
    rec = np.zeros(n, dtype=[("time", "f8"), ("c.i", "i4"), ("c.b", "?"), ("c.s", "U8")])
    rec["time"] = np.arange(n) * 0.5
    rec["c.i"] = np.arange(n) - 100
    rec["c.b"] = np.arange(n) % 3 == 0
    rec["c.s"] = [f"a,{i}" if i % 2 else f'q"{i}' for i in range(n)]
    record.write_csv(rec, tmp_path / "w.csv")
    with record.CSVStream(tmp_path / "s.csv", rec.dtype.names) as stream:
        stream.write(rec[:77])
        stream.write(rec[77:])
    assert (tmp_path / "s.csv").read_bytes() == (tmp_path / "w.csv").read_bytes()
    lines = (tmp_path / "w.csv").read_text().splitlines()
    assert lines[0] == "time,c.i,c.b,c.s" and len(lines) == n + 1
    assert lines[2] == '0.5,-99,0,"a,1"'
    back = record.read_csv(tmp_path / "w.csv")
    assert_array_equal(back["c.s"], rec["c.s"])
    assert_array_equal(back["c.i"], rec["c.i"])


_HEAP_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from orchestrator.cosim import record

    def rss():
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith("VmRSS:")) / 1024

    dtype = np.dtype([("time", "f8")] + [(f"c.y{i}", "f8") for i in range(45)])
    chunk = np.zeros(4096, dtype=dtype)
    rng = np.random.default_rng(1)
    for name in dtype.names:
        chunk[name] = rng.random(4096)
    with record.CSVStream(sys.argv[1], dtype.names) as stream:
        for i in range(30):
            stream.write(chunk)
            if i == 4:
                start = rss()
    print(rss() - start)
""")


def test_streaming_csv_keeps_the_heap_flat(tmp_path):
    """30 chunks of 4096 rows x 46 columns (the paper record's width) in a fresh
    process: RSS grows by less than 25 MB from the 5th chunk on (measured before the
    fix: 3.6 MB a chunk, about 90 MB over these 25; after: under 1 MB)."""
    out = subprocess.run([sys.executable, "-c", _HEAP_SCRIPT, str(tmp_path / "x.csv")],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    growth = float(out.stdout.strip())
    assert growth < 25.0, f"RSS grew by {growth:.1f} MB over 25 chunks"


def test_envelope_keeps_every_extreme_in_order():
    n = 100_001
    y = np.sin(np.arange(n) / 50.0)
    y[777], y[90_001], y[4_242] = 5.0, -7.0, np.nan
    rows = report.envelope(n, y)
    assert len(rows) <= 2 * report.PLOT_BINS + n // report.PLOT_BINS
    assert np.all(np.diff(rows) >= 0) and rows[0] >= 0 and rows[-1] == n - 1
    assert {777, 90_001, 4_242} <= set(rows.tolist())
    k = n // report.PLOT_BINS
    for b in (0, 13, report.PLOT_BINS - 1):  # each bin's own minimum and maximum
        block = y[b * k:(b + 1) * k]
        if np.isnan(block).any():
            continue
        inside = y[rows[(rows >= b * k) & (rows < (b + 1) * k)]]
        assert inside.max() == block.max() and inside.min() == block.min()
    assert_array_equal(report.envelope(10, np.arange(10.0)), np.arange(10))


def test_thin_keeps_the_last_row():
    assert_array_equal(report.thin(5), np.arange(5))
    rows = report.thin(100_001)
    assert rows[-1] == 100_000 and len(rows) <= 2 * report.PLOT_BINS + 1
    assert len(report.thin(0)) == 0


class _NoStream:
    def write(self, chunk):
        pass


@pytest.mark.skipif(not HAVE_FMUS, reason="fmus/ not built")
@pytest.mark.parametrize("t_end", [10.0, 100.0, 1000.0, 1e5])
def test_report_record_is_allocated_once_and_capped(t_end):
    """The rows ``simulate`` keeps for its report: one array, at most REPORT_BUDGET
    bytes (plus one row), whatever the run's length; filled in order, every n-th row."""
    checked = master.prepare(REPO / "assemblies" / "paper.toml", master.RunOptions(t_end=t_end))
    rows = checked.n_steps + 1
    every = max(1, -(-master.record_bytes(checked) // simulate.REPORT_BUDGET))
    tee = simulate.Tee(_NoStream(), every, master.record_dtype(checked), rows)
    assert tee.buffer is not None
    assert tee.buffer.nbytes <= simulate.REPORT_BUDGET + tee.buffer.itemsize
    if t_end <= 100.0:
        assert every == 1  # the paper's 100 s run is held whole
    dtype = master.record_dtype(checked)
    done = 0
    for size in (4097, 4097, 1000):
        chunk = np.zeros(size, dtype=dtype)
        chunk["time"] = np.arange(done, done + size)
        tee(chunk)
        done += size
    assert_array_equal(tee.record()["time"], np.arange(0, done, every))


#: Peak RSS bound of ``quadfmu simulate --t-end 150``, MB. Measured on the 2-core machine
#: (``python -c bench_memory.PEAK_LAUNCHER simulate --t-end 150``, twice each): 187 MB
#: as shipped; 226 MB with the CSV formatted a whole chunk at a time (``record._PIECE``
#: set to the chunk, the regression the module docstring names). The bound sits between,
#: about 18 MB from each: RSS peaks here are reproducible to under 1 MB.
PEAK_150S_MB = 205.0


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_FMUS, reason="fmus/ not built")
def test_peak_memory_of_a_150s_run(tmp_path):
    """``quadfmu simulate --t-end 150`` (150,001 rows, 167 MB of CSV): peak RSS under
    :data:`PEAK_150S_MB` (a 1,000 s run: 182-185 MB when last measured)."""
    out = tmp_path / "out"
    sys.path.insert(0, str(REPO / "bench"))
    from bench_memory import PEAK_LAUNCHER  # the child's own VmHWM, not wait4's figure

    proc = subprocess.run([sys.executable, "-c", PEAK_LAUNCHER, "simulate", "--t-end", "150",
                           "--out", str(out)], cwd=REPO, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    peak_mb = int(proc.stderr.rsplit("VmHWM", 1)[1].split()[0]) / 1024
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["report_every_nth_row"] == 2  # the thinned path, as a longer run
    assert metrics["n_rows_written"] == 150_001
    assert peak_mb < PEAK_150S_MB, (
        f"peak RSS {peak_mb:.0f} MB, over {PEAK_150S_MB:.0f} MB (shipped: 187 MB; formatting "
        "the CSV a whole chunk at a time: 226 MB)")

"""Helpers of the sweep tests: a tiny study, the real ``quadfmu sweep`` in a subprocess."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "assemblies" / "paper.toml"

TINY = f"""
name = "tiny"
assembly = "{PAPER.as_posix()}"
seed = 11
draws = 3
t_end = 1.0
nominal = false
metrics = ["rms_ex", "rms_ey", "rms_ez", "effort_M"]
set = {{ "plant.noise_std" = 0.001 }}
noise = {{ seeds = ["plant.seed"] }}

[[variants]]
name = "asmc"
position = "asmc"
table2 = "proposed"

[[variants]]
name = "pid"
position = "pid"
table2 = "pid"

[[uncertain]]
param = "plant.m"
dist = "uniform"
mode = "factor"
low = 0.8
high = 1.2

[[uncertain]]
param = "plant.x0"
dist = "normal"
mode = "offset"
mean = 0.0
std = 0.1
"""


@pytest.fixture
def tiny(tmp_path, monkeypatch) -> Path:
    """The tiny study file (3 draws x 2 variants x 1 s); the FMU cache in tmp_path."""
    monkeypatch.setenv("QUADFMU_FMU_CACHE", str(tmp_path / "fmu-cache"))
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def sweep(*args, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run ``quadfmu sweep ARGS`` in a subprocess (environment inherited)."""
    cmd = [sys.executable, "-c", "import sys; from orchestrator.cli import main; "
           "sys.exit(main())", "sweep", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def rows(folder: Path) -> list[dict]:
    """runs.parquet without the machine-dependent columns."""
    import pyarrow.parquet as pq

    table = pq.read_table(Path(folder) / "runs.parquet").to_pylist()
    return [{k: v for k, v in r.items() if not any(w in k for w in ("wall", "worker", "host"))}
            for r in table]


def _equal(u, v) -> bool:
    """Bit for bit, NaN equal to NaN."""
    return u == v or (isinstance(u, float) and isinstance(v, float)
                      and math.isnan(u) and math.isnan(v))


def _run_of(row: dict, index: int) -> str:
    return f"run {row['run_id']!r} (row {index})" if "run_id" in row else f"row {index}"


def assert_same_rows(a: list[dict], b: list[dict]) -> None:
    """Equal rows, bit for bit (NaN equals NaN); else an AssertionError naming the run
    and the column that differ first, with both values, and how many cells differ."""
    if len(a) != len(b):
        ids_a = [r.get("run_id") for r in a]
        ids_b = [r.get("run_id") for r in b]
        only_a = [i for i in ids_a if i not in ids_b]
        only_b = [i for i in ids_b if i not in ids_a]
        raise AssertionError(f"{len(a)} rows against {len(b)}; runs only in the first: "
                             f"{only_a[:5]}, only in the second: {only_b[:5]}")
    diffs = []
    for index, (x, y) in enumerate(zip(a, b, strict=True)):
        if x.keys() != y.keys():
            raise AssertionError(
                f"{_run_of(x, index)}: columns only in the first: "
                f"{sorted(x.keys() - y.keys())}, only in the second: {sorted(y.keys() - x.keys())}")
        diffs += [(index, k, x[k], y[k]) for k in x if not _equal(x[k], y[k])]
    if diffs:
        index, column, u, v = diffs[0]
        runs = sorted({str(a[i].get("run_id", i)) for i, *_ in diffs})
        raise AssertionError(
            f"{_run_of(a[index], index)}, column {column!r}: {u!r} != {v!r} "
            f"({len(diffs)} cells differ, in runs {runs[:8]}"
            f"{' ...' if len(runs) > 8 else ''})")

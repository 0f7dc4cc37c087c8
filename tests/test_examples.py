"""The scripts of examples/ run as a user runs them (docs/own-component.md): each in a
subprocess, from an empty folder, with a short flight, and what it writes is checked."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.cosim.record import read_csv

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"


def example(name: str, tmp_path: Path, *args) -> Path:
    """Run ``examples/NAME.py --out OUT ARGS`` from an empty folder; returns OUT."""
    out = tmp_path / "out"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    proc = subprocess.run([sys.executable, EXAMPLES / f"{name}.py", "--out", out, *args],
                          capture_output=True, text=True, timeout=600, cwd=cwd)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert list(cwd.iterdir()) == []  # writes only under --out
    return out


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_paper_from_python(tmp_path):
    from orchestrator.cosim import master
    from orchestrator.study import metrics

    out = example("paper_from_python", tmp_path, "--t-end", "0.5")
    s = summary(out)
    assert (s["t_end"], s["rows"]) == (0.5, 501)
    m = metrics.compute(master.run("paper", t_end=0.5))  # the same flight, in this process
    assert_allclose([s["rms_ex"], s["rms_ey"], s["rms_ez"]],
                    [m["rms_ex"], m["rms_ey"], m["rms_ez"]], rtol=1e-12, atol=0)
    assert (out / "paper.png").stat().st_size > 10_000


def test_swap_controller(tmp_path):
    out = example("swap_controller", tmp_path, "--t-end", "0.5")
    s = summary(out)
    assert sorted(s) == ["PositionASMC (paper)", "PositionPID (swapped in)"]
    a, b = s["PositionASMC (paper)"], s["PositionPID (swapped in)"]
    assert all(math.isfinite(v) for v in (*a.values(), *b.values()))
    assert abs(a["rms_ex"] - b["rms_ex"]) > 1e-4  # another controller flew
    assert (out / "swap.png").stat().st_size > 10_000


def gust_force(t, vx, vy, vz):
    """The example's gust force (its parameters in examples/wind_gust.py), world x and y."""
    s = np.clip((t - 2.0) / 2.0, 0.0, 1.0)
    wind = 0.5 * 4.0 * (1.0 - np.cos(2.0 * np.pi * s))
    rx, ry, rz = wind * math.cos(0.7854) - vx, wind * math.sin(0.7854) - vy, -vz
    k = 0.5 * 1.225 * 0.05 * np.sqrt(rx * rx + ry * ry + rz * rz)
    return k * rx, k * ry


def test_wind_gust_fmu_is_built_connected_and_flown(tmp_path):
    out = example("wind_gust", tmp_path, "--t-end", "4.5")
    assert (out / "WindGust.fmu").stat().st_size > 0
    rec = read_csv(out / "result.csv")
    t = rec["time"]
    # row k: the force at t_k from the wind at t_k and the plant's velocity at t_k
    # (examples/wind_gust/quadfmu_example_wind_gust.py; docs/timing.md, Disturbance inputs)
    fx, fy = gust_force(t, rec["plant.vx"], rec["plant.vy"], rec["plant.vz"])
    assert_allclose(rec["gust.Fd_x"], fx, rtol=1e-12, atol=1e-15)
    assert_allclose(rec["gust.Fd_y"], fy, rtol=1e-12, atol=1e-15)
    assert np.abs(rec["gust.Fd_x"][(t > 2.5) & (t < 3.5)]).min() > 0.05  # the gust blows
    s = summary(out)
    after = s["max_horizontal_error_after_3s_m"]
    assert after["gust"] > 3 * after["calm"], after  # and the plant feels it
    assert (out / "gust.png").stat().st_size > 10_000


def test_wind_gust_under_jacobi_reads_the_state_one_step_old(tmp_path):
    """docs/timing.md, Disturbance inputs: under Jacobi the force of row k is the one for
    t_k, computed from the velocity at t_{k-1}."""
    from orchestrator.cosim import master

    out = example("wind_gust", tmp_path, "--t-end", "0.1")
    rec = master.run(out / "gust.toml", t_end=3.0, ordering="jacobi")
    t, v = rec["time"], [rec[f"plant.v{a}"] for a in "xyz"]
    fx, _ = gust_force(t[1:], *(c[:-1] for c in v))
    assert_allclose(rec["gust.Fd_x"][1:], fx, rtol=1e-12, atol=1e-15)
    same_row, _ = gust_force(t[1:], *(c[1:] for c in v))
    assert np.abs(rec["gust.Fd_x"][1:] - same_row).max() > 1e-5  # not the same row's


def test_small_sweep_on_dask(tmp_path):
    out = example("small_sweep", tmp_path, "--t-end", "0.5", "--draws", "2", "--workers", "2")
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["label"] for r in rows] == ["asmc:0", "pid:0", "asmc:1", "pid:1"]
    assert all(r["status"] == "ok" for r in rows)
    mass = np.random.default_rng(2024).uniform(1.35, 1.65, 2)  # the script's draws
    assert_allclose([float(r["plant.m"]) for r in rows], np.repeat(mass, 2), rtol=1e-15)
    assert {c: v["runs"] for c, v in summary(out).items()} == {"asmc": 2, "pid": 2}
    assert (out / "sweep.png").stat().st_size > 10_000

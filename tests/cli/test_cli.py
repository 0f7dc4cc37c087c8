"""The CLI through subprocess: build, info, simulate, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.record import read_csv

REPO = Path(__file__).resolve().parents[2]


def quadfmu(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_fmus")
    proc = quadfmu("build", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "8 FMUs" in proc.stdout and "all validate clean" in proc.stdout
    return out


def test_build_writes_every_fmu_identical_to_committed(fmu_dir):
    for f in sorted((REPO / "fmus").glob("*.fmu")):
        assert (fmu_dir / f.name).read_bytes() == f.read_bytes(), f.name


def test_info(fmu_dir):
    proc = quadfmu("info", fmu_dir / "PositionASMC.fmu")
    assert proc.returncode == 0, proc.stderr
    for needle in ("PositionASMC", "Inputs (18)", "Outputs", "sigma_x", "xbar_scale[12]", "1/s"):
        assert needle in proc.stdout, needle
    bad = quadfmu("info", "NoSuch.fmu")
    assert bad.returncode == 2 and "no FMU" in bad.stderr


def test_simulate_short(fmu_dir, tmp_path):
    out = tmp_path / "run"
    proc = quadfmu("simulate", "--t-end", "0.5", "--fmu-dir", fmu_dir, "--out", out,
                   "--set", "plant.m=1.6")
    assert proc.returncode == 0, proc.stderr
    rec = read_csv(out / "result.csv")
    assert rec.dtype.names[0] == "time" and len(rec) == 501
    assert {f"plant.{v}" for v in ("x", "y", "z", "w1", "T_act", "saturated")} <= set(
        rec.dtype.names)
    m = json.loads((out / "metrics.json").read_text())
    assert {"rms_ex", "rms_ey", "rms_ez"} <= set(m)
    for f in ("report.md", "path3d.png", "position_errors.png", "euler_angles.png"):
        assert (out / f).exists(), f


def test_simulate_open_loop_and_jacobi(fmu_dir, tmp_path):
    out = tmp_path / "ol"
    proc = quadfmu("simulate", "--assembly", REPO / "assemblies" / "open_loop.toml",
                   "--t-end", "1", "--ordering", "jacobi", "--fmu-dir", fmu_dir, "--out", out)
    assert proc.returncode == 0, proc.stderr
    rec = read_csv(out / "result.csv")
    assert abs(rec["plant.z"][-1] - 1.0) < 1e-9  # hover thrust, level start, no disturbance


def test_simulate_misspelt_parameter_fails_before_running(fmu_dir, tmp_path):
    proc = quadfmu("simulate", "--t-end", "0.1", "--fmu-dir", fmu_dir, "--out", tmp_path / "x",
                   "--set", "plant.mass=1.6")
    assert proc.returncode == 2
    assert "mass" in proc.stderr and "plant" in proc.stderr


def test_simulate_failure_keeps_what_was_recorded(fmu_dir, tmp_path):
    """A huge pitch disturbance flips the vehicle: the error names FMU, variable, time; CSV kept."""
    out = tmp_path / "fail"
    proc = quadfmu("simulate", "--t-end", "5", "--fmu-dir", fmu_dir, "--out", out,
                   "--set", "plant.d2y=500")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "plant" in proc.stderr and "theta" in proc.stderr and "t=" in proc.stderr
    rec = read_csv(out / "result.csv")
    assert 1 < len(rec) < 5001

"""The CLI through subprocess: build, info, simulate, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from orchestrator.cosim.record import read_csv
from tests.fmu.test_build import assert_info_matches_model_description

REPO = Path(__file__).resolve().parents[2]


def quadfmu(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def fmu_dir(quadfmu_build):
    """The session's ``quadfmu build --out`` (a real subprocess, tests/conftest.py)."""
    return quadfmu_build.folder


def test_build_says_what_it_built(quadfmu_build):
    assert "8 FMUs" in quadfmu_build.stdout and "all validate clean" in quadfmu_build.stdout


def test_build_writes_every_fmu_identical_to_committed(fmu_dir):
    for f in sorted((REPO / "fmus").glob("*.fmu")):
        assert (fmu_dir / f.name).read_bytes() == f.read_bytes(), f.name


def test_info(fmu_dir):
    from controller_fmu.laws.asmc import ASMCLaw, ASMCParams

    path = fmu_dir / "PositionASMC.fmu"
    proc = quadfmu("info", path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0].startswith("PositionASMC  (PositionASMC.fmu, FMI 2.0, ")
    info = assert_info_matches_model_description(proc.stdout, path)
    # what the controller's own sources say, independently of the model description
    assert list(info["Inputs"]) == list(ASMCLaw.INPUTS) and len(ASMCLaw.INPUTS) == 18
    assert list(info["Outputs"]) == list(ASMCLaw.OUTPUTS)
    assert info["Inputs"]["vz"][:3] == ("Real", "m/s", "0")
    assert info["Outputs"]["T"][:3] == ("Real", "N", None)
    p = ASMCParams()
    kind, unit, default, desc = info["Parameters"]["sigma_x"]
    assert (kind, unit) == ("Real", "1/s") and desc.startswith("sliding-surface gain sigma")
    assert_allclose(float(default), p.sigma_x, rtol=1e-12)
    scale = [info["Parameters"][f"xbar_scale[{i}]"] for i in range(1, 13)]
    assert "xbar_scale[13]" not in info["Parameters"]
    assert_allclose([float(row[2]) for row in scale], p.xbar_scale, rtol=1e-12)
    assert info["Parameters"]["n_neurons"][:2] == ("Integer", "-")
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

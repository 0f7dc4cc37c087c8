"""Ecos, a C++ co-simulation engine (multi-threaded by default), as a host of our FMUs.

Ecos's command-line tool comes in the ``ecospy`` wheel (pinned in the test extra) as
``ecospy/binaries/ecos``, without its execute bit; it needs Debian's ``libtbb12``, which
:func:`ecos` installs with apt-get when it is missing and the tests run as root (CI does).
Ecos is not a Python process: the FMUs' loader starts the interpreter ``QUADFMU_PYTHON``
names. Ecos writes 6 decimals, so its CSV agrees with our master to 1e-6 absolute plus 1e-6
relative (Ecos is the independent reference here).
"""

from __future__ import annotations

import csv
import importlib.util
import os
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import master
from orchestrator.cosim.description import read_interval_outputs
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.model import Assembly, Component, Experiment
from orchestrator.cosim.system.ssp_writer import write_ssp

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
ATOL = RTOL = 1e-6  # Ecos's CSV has 6 decimals


def _missing_libraries(binary: Path) -> list[str]:
    out = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    return [line.split()[0] for line in out.splitlines() if "not found" in line]


@pytest.fixture(scope="module")
def ecos(tmp_path_factory) -> Path:
    """Ecos's CLI, copied with its libraries into a folder where it may be executed."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy is not installed (pip install -e '.[test]')")
    folder = tmp_path_factory.mktemp("ecos")
    shutil.copytree(Path(spec.origin).parent / "binaries", folder, dirs_exist_ok=True)
    binary = folder / "ecos"
    binary.chmod(binary.stat().st_mode | stat.S_IXUSR)
    missing = _missing_libraries(binary)
    if missing and hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        cmd = ["apt-get", "install", "-y", "--no-install-recommends", "libtbb12"]
        if subprocess.run(cmd, capture_output=True, env=env).returncode != 0:
            subprocess.run(["apt-get", "update"], capture_output=True, env=env)
            subprocess.run(cmd, capture_output=True, env=env)
        missing = _missing_libraries(binary)
    if missing:
        pytest.skip(f"Ecos needs {', '.join(missing)} (Debian: apt-get install libtbb12)")
    return binary


def run_ecos(ecos: Path, path: Path, stop: float, cwd: Path) -> tuple[list[str], np.ndarray]:
    """``ecos simulate``; its CSV as (header, rows). Ecos sums its time as floats, so the
    stop time asked for lies half a step past the last one."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_"))}
    env["QUADFMU_PYTHON"] = sys.executable
    cwd.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([str(ecos), "simulate", "--path", str(path), "--stopTime",
                           str(stop + 5e-4), "--stepSize", "0.001"],
                          capture_output=True, text=True, timeout=600, cwd=cwd, env=env)
    assert proc.returncode == 0, f"ecos exit {proc.returncode}: {proc.stdout[-2000:]}{proc.stderr}"
    files = list(cwd.glob("*.csv"))
    assert len(files) == 1, (files, proc.stdout[-2000:])
    with open(files[0], newline="") as f:
        first = f.readline()
        rows = list(csv.reader(f))
    # Ecos does not quote its header, and array names hold commas (F1[2,4]): its
    # separator is ", "
    header = [h.strip() for h in first.rstrip("\r\n").split(", ")]
    data = np.array([[float(v) for v in r] for r in rows])
    assert data.shape[1] == len(header), (len(header), data.shape)
    return header, data


def test_ecos_runs_each_fmu_alone(ecos, built_fmus, tmp_path):
    for name, fmu in sorted(built_fmus.items()):
        header, data = run_ecos(ecos, fmu, 0.2, tmp_path / name)
        assert data.shape[0] == 201, (name, data.shape)
        np.testing.assert_allclose(data[:, header.index("time")], np.arange(201) * 1e-3,
                                   atol=1e-9)
        alone = Assembly(name=name, experiment=Experiment(step=1e-3, t_end=0.2),
                         components=(Component("instance", fmu.name),), fmu_dir=fmu.parent)
        ours = master.run(alone)
        outputs = [n for n in ours.dtype.names if n != "time"]
        assert outputs, name
        with zipfile.ZipFile(fmu) as z:
            interval = set(read_interval_outputs(z.read("modelDescription.xml")))
        for col in outputs:
            var = col.split(".", 1)[1]
            theirs = data[:, header.index(f"instance::{var}[REAL]")]
            if var in interval:
                # Ecos writes what the FMU outputs at each time; our record writes an interval
                # output (a command held over [t_k, t_k+1), docs/timing.md) in row t_k, and
                # leaves the last row empty
                assert np.isnan(ours[col][-1]) and not np.isnan(ours[col][:-1]).any(), col
                theirs, mine = theirs[1:], ours[col][:-1]
            else:
                mine = ours[col]
            np.testing.assert_allclose(theirs, mine, atol=ATOL, rtol=RTOL,
                                       err_msg=f"{name}: {col}")


def test_ecos_runs_the_paper_ssp_multithreaded(ecos, built_fmus, tmp_path):
    """The exported paper SSP, 2 s, Ecos in parallel mode, against our Jacobi run (Ecos's
    fixed-step algorithm exchanges values after each step, as Jacobi does)."""
    fmu_dir = next(iter(built_fmus.values())).parent
    paper = load_assembly(REPO / "assemblies" / "paper.toml", fmu_dir=fmu_dir)
    paper = paper.with_experiment(ordering="jacobi", t_end=2.0)
    archive = write_ssp(paper, tmp_path / "paper.ssp")
    header, data = run_ecos(ecos, archive, 2.0, tmp_path / "run")
    ours = master.run(paper)
    assert data.shape[0] == len(ours) == 2001
    worst = 0.0
    for s in STATES:
        theirs = data[:, header.index(f"plant::{s}[REAL]")]
        np.testing.assert_allclose(theirs, ours[f"plant.{s}"], atol=ATOL, rtol=RTOL,
                                   err_msg=f"plant.{s}")
        worst = max(worst, float(np.max(np.abs(theirs - ours[f"plant.{s}"]))))
    # docs/hosts.md: "at most 5.0e-7", the rounding of Ecos's 6 decimals
    assert worst <= 5.0e-7 + 1e-12, worst

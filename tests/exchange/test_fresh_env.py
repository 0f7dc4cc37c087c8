"""Self-contained FMUs: they run in a fresh virtual environment holding only numpy and fmpy.

The venv is made once per session (``python -m venv``, then ``pip install numpy fmpy``:
neither quadfmu nor pythonfmu is installed there). Each FMU is driven there by
``tests/fmu/fmu_driver.py`` (which never imports quadfmu) on realistic inputs (the
regression inputs, held over each step) and must give what it gives in this environment;
then the per-FMU regression references are checked with the venv's fmpy. The test is
skipped, with the reason, only when pip cannot reach the package index (under ``CI=true``
that skip is a failure: see tests/conftest.py). The venv gets the same fmpy version as this
environment, since the driver hooks fmpy's call wrapper.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

from orchestrator.study import regress

pytestmark = pytest.mark.slow  # builds a fresh venv with pip

REPO = Path(__file__).resolve().parents[2]
DRIVER = REPO / "tests" / "fmu" / "fmu_driver.py"
N_STEPS = 500
#: what pip prints when it cannot reach the index (then the test is skipped, not failed)
NETWORK_ERRORS = ("NewConnectionError", "Failed to establish a new connection",
                  "Temporary failure in name resolution", "Name or service not known",
                  "Network is unreachable", "ConnectTimeoutError", "ReadTimeoutError",
                  "ProxyError", "Max retries exceeded", "Retrying (Retry(")


@pytest.fixture(scope="session")
def fresh_python(tmp_path_factory) -> str:
    """The interpreter of a new venv with only numpy and fmpy (and their dependencies)."""
    folder = tmp_path_factory.mktemp("fresh-venv")
    venv.EnvBuilder(with_pip=True, clear=True).create(folder)
    python = str(folder / ("Scripts" if os.name == "nt" else "bin") / "python")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([python, "-m", "pip", "install", "--disable-pip-version-check",
                           "--no-input", "--retries", "2", "--timeout", "30", "numpy",
                           f"fmpy=={version('fmpy')}"],  # the driver reads fmpy internals
                          capture_output=True, text=True, timeout=900, env=env)
    if proc.returncode != 0:
        log = proc.stdout + proc.stderr
        if any(e in log for e in NETWORK_ERRORS):
            pytest.skip(f"pip cannot reach the package index: {log.strip().splitlines()[-1]}")
        pytest.fail(f"pip install numpy fmpy failed in a fresh venv:\n{log}")
    return python


def drive(python: str, fmu: Path, job: dict, tmp: Path) -> dict:
    tmp.mkdir(parents=True, exist_ok=True)
    job = dict(job, fmu=str(fmu))
    (tmp / "job.json").write_text(json.dumps(job))
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([python, "-I", str(DRIVER), str(tmp / "job.json"),
                           str(tmp / "out.npz")], capture_output=True, text=True, cwd=tmp,
                          timeout=300, env=env)
    assert proc.returncode == 0, f"{fmu.name}: driver failed ({proc.returncode}):\n" \
                                 f"{proc.stdout}\n{proc.stderr}"
    with np.load(tmp / "out.npz", allow_pickle=True) as z:
        return {"y": z["y"], "status": int(z["status"]), "log": list(z["log"]),
                "foreign": json.loads(str(z["foreign"]))}


def job_for(name: str) -> dict:
    """The first N_STEPS steps of the FMU's regression case, inputs held over each step."""
    manifest = regress.load_manifest()
    case = manifest["fmus"][name]
    h = manifest["h"]
    names, table = regress.read_csv(regress.DATA / f"{name}_in.csv")
    t = np.arange(N_STEPS) * h
    inputs = np.column_stack([np.interp(t, table[:, 0], table[:, i + 1])
                              for i in range(len(names))]) if names else np.zeros((N_STEPS, 0))
    return {"h": h, "params": case["params"], "input_names": names,
            "inputs": inputs.tolist(), "n_steps": N_STEPS}


def test_fresh_env_has_no_quadfmu_and_no_pythonfmu(fresh_python):
    code = ("import importlib.util as u, json; print(json.dumps({m: u.find_spec(m) is not None "
            "for m in ('orchestrator', 'fmu_base', 'plant_fmu', 'controller_fmu', "
            "'pythonfmu', 'numpy', 'fmpy')}))")
    out = subprocess.run([fresh_python, "-I", "-c", code], capture_output=True, text=True,
                         check=True).stdout
    found = json.loads(out)
    assert found.pop("numpy") and found.pop("fmpy")
    assert not any(found.values()), found


def test_every_fmu_runs_alone_in_the_fresh_env(fresh_python, built_fmus, tmp_path):
    names = sorted(built_fmus)

    def both(name):
        job = job_for(name)
        fresh = drive(fresh_python, built_fmus[name], job, tmp_path / name / "fresh")
        here = drive(sys.executable, built_fmus[name], job, tmp_path / name / "here")
        return name, fresh, here

    with ThreadPoolExecutor(max_workers=4) as pool:
        for name, fresh, here in pool.map(both, names):
            assert fresh["status"] == 0, (name, fresh["log"])
            assert fresh["foreign"] == {}, (name, fresh["foreign"])
            assert fresh["y"].shape == (N_STEPS + 1, here["y"].shape[1])
            assert np.all(np.isfinite(fresh["y"])), name
            assert np.allclose(fresh["y"], here["y"], rtol=1e-9, atol=1e-12), name


def test_regression_references_hold_in_the_fresh_env(fresh_python, built_fmus, tmp_path):
    results = regress.check_all(built_fmus, workdir=tmp_path, workers=4, python=fresh_python)
    bad = [m for m in results.values() if m]
    assert not bad, "\n".join(bad)

"""Per-FMU regression: each FMU alone through fmpy.simulate_fmu against its reference.

Each FMU runs in its own process (``python -I orchestrator/study/regress/worker.py``,
which imports only numpy and fmpy), as a user of another tool would run it; see the module
docstring of :mod:`orchestrator.study.regress` for how fmpy feeds the inputs.
When an FMU's behaviour changes on purpose, ``quadfmu regress --update`` regenerates the
references (and the last test here checks that it reproduces the stored files exactly).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from orchestrator.cosim.description import fmu_info
from orchestrator.study import regress

DATA = regress.DATA
MANIFEST = regress.load_manifest(DATA)
FMUS = sorted(MANIFEST["fmus"])


@pytest.fixture(scope="module")
def results(built_fmus, tmp_path_factory):
    """Every FMU run alone, four processes at a time: name -> None or a message."""
    return regress.check_all(built_fmus, DATA, workdir=tmp_path_factory.mktemp("regress"),
                             workers=4)


def test_every_fmu_has_a_reference(built_fmus):
    assert sorted(built_fmus) == FMUS
    total = 0
    for name in FMUS:
        case = MANIFEST["fmus"][name]
        info = fmu_info(built_fmus[name])
        assert case["outputs"] == [o for o in info.outputs
                                   if info.variables[o].type == "Real"], name
        assert set(case["inputs"]) <= set(info.inputs), name
        assert bool(case["inputs"]) == bool(info.inputs), name
        names, table = regress.read_csv(DATA / f"{name}_in.csv")
        assert names == case["inputs"]
        k = np.rint(table[:, 0] / MANIFEST["h"]).astype(int)
        assert np.array_equal(table[:, 0], k * MANIFEST["h"]), "CSV times must be k*h exactly"
        assert np.all(np.diff(k) > 0), "no repeated times (fmpy would see input events)"
        assert np.all(np.isfinite(table))
        total += sum((DATA / f"{name}_{s}.csv").stat().st_size for s in ("in", "ref"))
    assert total < 3e6, f"regression data is {total / 1e6:.2f} MB"


@pytest.mark.parametrize("name", FMUS)
def test_fmu_reproduces_its_reference(results, name):
    assert results[name] is None, results[name]


def test_message_names_the_signal_and_the_first_time(tmp_path):
    name = "QuadrotorPlant"
    outputs, ref = regress.read_csv(DATA / f"{name}_ref.csv")
    h, n = MANIFEST["h"], round(MANIFEST["t_end"] / MANIFEST["h"])
    time = np.arange(n + 1) * h
    y = np.full((n + 1, len(outputs)), np.nan)
    rows = np.rint(ref[:, 0] / h).astype(int)
    y[rows] = ref[:, 1:]
    result = {"time": time, "y": y}
    assert regress.compare(name, result, MANIFEST, DATA) is None
    theta, w1 = outputs.index("theta"), outputs.index("w1")
    y[rows[100]:, theta] += 1e-6
    y[rows[150]:, w1] += 1.0
    msg = regress.compare(name, result, MANIFEST, DATA)
    assert msg.startswith(f"{name}: output 'theta' first differs at t = {100 * 5 * h:.3f} s")
    assert "later also w1" in msg


def test_update_reproduces_the_stored_files(built_fmus, tmp_path):
    fmu_dir = next(iter(built_fmus.values())).parent
    out = tmp_path / "data"
    cmd = [sys.executable, "-m", "orchestrator.cli", "regress", "--fmu-dir", str(fmu_dir),
           "--data", str(out)]
    env = dict(os.environ)
    proc = subprocess.run(cmd + ["--update"], capture_output=True, text=True, timeout=600,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    for stored in sorted(DATA.glob("*.csv")):
        fresh = out / stored.name
        assert fresh.read_bytes() == stored.read_bytes(), (
            f"{stored.name} is stale: run 'quadfmu regress --update'")
    proc = subprocess.run(cmd + ["--only", "Trajectory"], capture_output=True, text=True,
                          timeout=600, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Trajectory       ok" in proc.stdout


"""README, "A run of the default assembly": ``quadfmu simulate`` (the paper's Fig. 2
assembly, 100 s circle at 1 ms) and every figure the README states about that run.

The flight is run once for the module, as a user would (``quadfmu simulate --fmu-dir F
--out TMP`` in a subprocess, on a fresh build). Each figure is read from the
``metrics.json`` the command writes and, independently, recomputed from its
``result.csv``, so the claim holds for the record and for what the command reports.

Not tested here: the table's "in-process prototype" column (numbers quoted from a
document outside this repository) and the wall-time sentences (timings are measured
by the scripts in ``bench/``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.cosim.record import read_csv
from tests.claims.conftest import assert_rounds_to, quadfmu

pytestmark = [pytest.mark.claims, pytest.mark.slow]

#: README table, column "this run"
RMS = {"x": "0.00539", "y": "0.00691", "z": "0.02628"}
#: README: "max 2.80e-3, 2.83e-3, 7e-6 rad for φ, θ, ψ" (after 2 s)
ATT_MAX = {"phi": "2.80e-3", "theta": "2.83e-3", "psi": "7e-6"}
#: README: "stay below 2.9e-3 rad after 2 s"
ATT_BOUND = 2.9e-3
#: README: "54 saturated steps, all in the first second"
SATURATED = 54


@pytest.fixture(scope="module")
def paper_run(claims_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_run")
    proc = quadfmu("simulate", "--fmu-dir", claims_fmus, "--out", out, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    rec = read_csv(out / "result.csv")
    return metrics, rec, proc.stdout


def _attitude_errors(rec):
    """Angle errors against the raw set-points (README: the position controller's φd,
    θd, the trajectory's ψd), rows with t >= 2 s."""
    t = np.asarray(rec["time"], float)
    late = t >= 2.0
    sp = {"phi": np.asarray(rec["position.phid"], float),
          "theta": np.asarray(rec["position.thetad"], float),
          "psi": np.asarray(rec["trajectory.psid"], float)}
    for a in ("phi", "theta"):  # the last row's interval columns are empty: hold the command
        assert np.isnan(sp[a][-1]) and np.isfinite(sp[a][:-1]).all()
        sp[a][-1] = sp[a][-2]
    return {a: np.abs(sp[a] - np.asarray(rec[f"plant.{a}"], float))[late] for a in sp}


def test_the_default_run_is_the_paper_scenario(paper_run):
    metrics, rec, stdout = paper_run
    assert metrics["t_end"] == 100.0 and metrics["n_rows"] == 100_001
    assert len(rec) == 100_001 and rec["time"][-1] == 100.0
    assert_allclose(np.diff(rec["time"]), 1e-3, rtol=0, atol=1e-9)
    # the command prints the same three figures as the README's table
    assert "RMS e_x 0.00539  e_y 0.00691  e_z 0.02628 m" in stdout


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_rms_position_error_this_run(paper_run, axis):
    metrics, rec, _ = paper_run
    e = np.asarray(rec[f"trajectory.{axis}d"], float) - np.asarray(rec[f"plant.{axis}"], float)
    from_csv = float(np.sqrt(np.mean(e * e)))
    # result.csv carries 17 significant digits: the recomputed RMS is the reported one
    assert_allclose(from_csv, metrics[f"rms_e{axis}"], rtol=1e-12, atol=0)
    assert_rounds_to(metrics[f"rms_e{axis}"], RMS[axis], f"RMS e_{axis} [m] (this run)")


def test_54_saturated_steps_all_in_the_first_second(paper_run):
    metrics, rec, _ = paper_run
    assert metrics["saturated_steps"] == SATURATED
    assert metrics["saturated_steps_after_1s"] == 0
    sat = np.asarray(rec["plant.saturated"], float)[:-1]  # interval column: row N is empty
    t = np.asarray(rec["time"], float)[:-1]
    flagged = t[sat > 0.5]
    assert flagged.size == SATURATED
    # row k describes [t_k, t_k + 1 ms): every saturated step ends by t = 1 s
    assert flagged.max() + 1e-3 <= 1.0 + 1e-12, f"last saturated step starts at {flagged.max()}"


def test_attitude_errors_after_2s(paper_run):
    metrics, rec, _ = paper_run
    errs = _attitude_errors(rec)
    for a, stated in ATT_MAX.items():
        reported = metrics[f"max_abs_e{a}_after_2s"]
        assert_allclose(errs[a].max(), reported, rtol=1e-12, atol=0, err_msg=a)
        assert_rounds_to(reported, stated, f"max |e_{a}| after 2 s [rad]")
        assert reported < ATT_BOUND, f"|e_{a}| after 2 s reaches {reported:.3g} rad"

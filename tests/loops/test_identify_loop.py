"""Algorithm 1 through the master and the FMUs built from the working tree: a short run
(T1 = 3 s, experiment 0 and one MFISMC iteration, which does not converge at ε = 1e-2).

It checks the verb's files, numbering and sample accounting, and that even this short
run identifies G near diag(1/J). The figures of docs/experiments.md (the 20 s run,
converged after 2 iterations) are held by ``tests/claims/test_identify_claims.py``.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from orchestrator import cli
from orchestrator.study import identify as idf


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def short_run(built_fmus, tmp_path_factory):
    """``quadfmu identify`` with T1 = 3 s: experiment 0 (PID) and one MFISMC iteration."""
    fmu_dir = next(iter(built_fmus.values())).parent
    out = tmp_path_factory.mktemp("identify")
    before = _digest(idf.DEFAULTS_FILE)
    rc = cli.main(["identify", "--t1", "3", "--max-iter", "1", "--fmu-dir", str(fmu_dir),
                   "--out", str(out)])
    return rc, out, before


def test_writes_iteration_files_and_leaves_defaults_alone(short_run):
    rc, out, before = short_run
    assert rc == 0
    for f in ("iterations.json", "identified.json", "iterations.png", "identify.md"):
        assert (out / f).is_file(), f
    its = json.loads((out / "iterations.json").read_text())["iterations"]
    assert [i["iteration"] for i in its] == [0, 1]
    assert [i["controller"] for i in its] == ["pid", "mfismc"]
    assert its[0]["relative_change"] is None and its[1]["relative_change"] > 0
    for i in its:
        assert i["n_samples"] + i["n_dropped_saturated"] + i["n_dropped_nonfinite"] == 3000
    assert _digest(idf.DEFAULTS_FILE) == before  # only --update-defaults rewrites it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is False and summary["iterations"] == 1
    assert its[1]["relative_change"] > 1e-2  # one iteration is not enough at T1 = 3 s
    assert "**Not converged** after 1 iteration(s)" in (out / "identify.md").read_text()


def test_G_diagonal_near_inverse_inertia(short_run):
    _, out, _ = short_run
    from controller_fmu.laws.mfismc import load_defaults

    ident = load_defaults(out / "identified.json")
    G = np.asarray(ident["G"])
    ref = 1.0 / np.asarray(idf.PAPER_J)
    # measured on this 3 s run: diagonal within 0.24 % of 1/J, off-diagonal at most
    # 0.42 % of its diagonal; the bounds are about twice that, so a regression that
    # identifies G twice as badly fails
    np.testing.assert_allclose(np.diag(G), ref, rtol=5e-3, atol=0)
    off = np.abs(G - np.diag(np.diag(G))) / np.diag(G)[:, None]
    assert off.max() < 1e-2
    # the z axis has no gyroscopic term (Jx = Jy): identified exactly even here
    np.testing.assert_allclose(G[2, 2], ref[2], rtol=1e-12, atol=0)
    assert "quadfmu identify --t1 3" in ident["source"]

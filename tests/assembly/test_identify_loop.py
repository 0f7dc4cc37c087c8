"""Algorithm 1 through the master and the FMUs built from the working tree (short run)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from orchestrator import cli
from orchestrator.experiments import identify as idf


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


def test_G_diagonal_near_inverse_inertia(short_run):
    _, out, _ = short_run
    from controller_fmu.laws.mfismc import load_defaults

    ident = load_defaults(out / "identified.json")
    G = np.asarray(ident["G"])
    ref = 1.0 / np.asarray(idf.PAPER_J)
    np.testing.assert_allclose(np.diag(G), ref, rtol=0.05)
    off = np.abs(G - np.diag(np.diag(G))) / np.diag(G)[:, None]
    assert off.max() < 0.05
    assert "quadfmu identify --t1 3" in ident["source"]

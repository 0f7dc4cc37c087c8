"""docs/experiments.md, Identification, measured: ``quadfmu identify`` and every figure
that section states, that the shipped defaults are this identification, and
``--update-defaults`` (refusal of a run that did not converge; a real rewrite).

The page's command (``quadfmu identify --fmu-dir F --out TMP``) runs once for the
module in a subprocess on a fresh build; the figures are read from the files it writes
(``iterations.json``, ``identified.json``, ``summary.json``, ``identify.md``).

The tracked ``src/controller_fmu/data/mfismc_defaults.json`` is never left modified: the
real rewrite goes to a copy (``--defaults-file``), and the refusal test, which aims at the
tracked file itself, restores its bytes in ``finally`` should the refusal ever fail.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fmpy import read_model_description
from numpy.testing import assert_allclose

from orchestrator.study import identify as idf
from tests.claims.conftest import held_in, quadfmu

#: the figures of this module are stated in docs/experiments.md, Results measured here
assert_rounds_to = held_in("docs/experiments.md")

pytestmark = [pytest.mark.claims, pytest.mark.slow]

#: the page: "identified G diagonal 57.325 / 57.233 / 31.496"
G_DIAG = ("57.325", "57.233", "31.496")
#: the page: "against 1/J = 57.307 / 57.307 / 31.496"
INV_J = ("57.307", "57.307", "31.496")
#: the page: "relative change 3.3e-2, then 1.7e-3 <= eps = 1e-2"
CHANGES = ("3.3e-2", "1.7e-3")
EPS = 1e-2

#: The shipped defaults against a fresh identification. The flights are deterministic
#: (noise off, fixed 1 ms step, the same FMU code), so on one platform the fresh result
#: is bit-identical to the committed one (measured: difference 0.0). Another BLAS/LAPACK
#: (lstsq) or libm may change the last bits, which the two closed-loop iterations carry
#: on; 1e-9 relative leaves room for that and is five orders below any real change of
#: the identification (T1 = 5 s instead of 20 s moves G by about 1e-3 relative).
#: Entries that are zero in exact arithmetic (F1's z row against the angles, about 1e-13)
#: are round-off on every platform and differ by 100 % between CPUs (seen: Intel against
#: AMD EPYC, the same wheels), so the bound is also 1e-9 of the matrix's largest entry.
SHIPPED_RTOL = 1e-9


def _json(path):
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def run(claims_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("identify")
    proc = quadfmu("identify", "--fmu-dir", claims_fmus, "--out", out, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {
        "out": out,
        "stdout": proc.stdout,
        "iterations": _json(out / "iterations.json")["iterations"],
        "identified": _json(out / "identified.json"),
        "summary": _json(out / "summary.json"),
        "md": (out / "identify.md").read_text(),
    }


def test_converged_after_2_mfismc_iterations(run):
    its, s = run["iterations"], run["summary"]
    assert [i["controller"] for i in its] == ["pid", "mfismc", "mfismc"]
    assert s["converged"] is True and s["iterations"] == 2 and s["eps"] == EPS
    assert "Converged after 2 iteration(s)" in run["md"]


def test_relative_changes_then_stop(run):
    changes = [i["relative_change"] for i in run["iterations"]]
    assert changes[0] is None  # experiment 0 (PID) has nothing to compare with
    for got, stated in zip(changes[1:], CHANGES, strict=True):
        assert_rounds_to(got, stated, "relative change of [F1 G]")
    assert changes[1] > EPS >= changes[2]  # iteration 1 does not stop the loop, 2 does
    assert run["summary"]["final_change"] == changes[2]


def test_G_diagonal_against_inverse_inertia(run, claims_fmus):
    G = np.asarray(run["identified"]["G"], float)
    for g, stated in zip(np.diag(G), G_DIAG, strict=True):
        assert_rounds_to(g, stated, "identified G diagonal")
    # 1/J from the plant FMU's own default inertias (the scenario flown)
    md = read_model_description(str(claims_fmus / "QuadrotorPlant.fmu"))
    J = {v.name: float(v.start) for v in md.modelVariables if v.name in ("Jx", "Jy", "Jz")}
    inv_j = 1.0 / np.array([J["Jx"], J["Jy"], J["Jz"]])
    for x, stated in zip(inv_j, INV_J, strict=True):
        assert_rounds_to(x, stated, "1/J")
    assert_allclose(run["summary"]["physics"]["reference_diag"], inv_j, rtol=1e-15, atol=0)
    rel = np.abs(np.diag(G) * np.array([J["Jx"], J["Jy"], J["Jz"]]) - 1.0)
    # the page: "within 0.13 %" -- the largest error is that figure
    assert rel.max() <= 0.13e-2
    assert_rounds_to(100 * rel.max(), "0.13", "largest |G_ii J_i - 1| [%]")
    assert_allclose(run["summary"]["physics"]["max_abs_diag_rel_error"], rel.max(),
                    rtol=1e-12, atol=0)


def test_largest_off_diagonal_of_its_diagonal(run):
    G = np.asarray(run["identified"]["G"], float)
    off = np.abs(G) / np.abs(np.diag(G))[:, None]
    np.fill_diagonal(off, 0.0)
    assert_rounds_to(100 * off.max(), "0.14", "largest off-diagonal / its diagonal [%]")
    assert_allclose(run["summary"]["physics"]["max_offdiag_rel"], off.max(), rtol=1e-12, atol=0)


def test_z_axis_without_gyroscopic_term_is_exact_and_F1_angle_entries(run):
    """the page: the remaining error is the gyroscopic term (Jy − Jz)/Jx·q·r, which F1's
    angle columns absorb. The z axis has none (Jx = Jy), so its row is identified exactly;
    the φ and θ rows carry angle entries of 0.61 to 0.89 in magnitude."""
    F1 = np.asarray(run["identified"]["F1"], float)
    G = np.asarray(run["identified"]["G"], float)
    assert_allclose(G[2, 2], 1 / 3.175e-2, rtol=1e-12, atol=0)
    assert_allclose(G[2, :2], 0.0, rtol=0, atol=1e-9)
    assert_allclose(F1[2], 0.0, rtol=0, atol=1e-9)
    angle = np.abs(F1[:2, :2])
    assert_rounds_to(angle.min(), "0.61", "smallest |F1| phi/theta angle entry")
    assert_rounds_to(angle.max(), "0.89", "largest |F1| phi/theta angle entry")
    assert np.abs(F1[:2, 2]).max() < 2e-3  # the psi column takes no part


def test_shipped_defaults_are_this_identification(run, claims_fmus):
    from controller_fmu.laws.mfismc import load_defaults

    shipped = _json(idf.DEFAULTS_FILE)
    assert load_defaults()["source"] == shipped["source"]  # the file the package loads
    for k in ("F1", "G"):
        scale = np.abs(np.asarray(shipped[k])).max()
        assert_allclose(run["identified"][k], shipped[k], rtol=SHIPPED_RTOL,
                        atol=SHIPPED_RTOL * scale, err_msg=k)
    assert "converged after 2 iteration(s)" in shipped["source"]
    assert "--t1 20 --eps 0.01" in shipped["source"]  # the page's command, defaults
    # and the fresh MFISMC FMU carries them as its parameter defaults; its
    # modelDescription prints 16 significant digits, which need not round-trip a double
    # (measured: 7 of the 27 entries one ulp off), hence rtol 1e-15 rather than equality
    md = read_model_description(str(claims_fmus / "AttitudeMFISMC.fmu"))
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    for k, shape in (("F1", (3, 6)), ("G", (3, 3))):
        fmu = np.array([[start[f"{k}[{i + 1},{j + 1}]"] for j in range(shape[1])]
                        for i in range(shape[0])])
        assert_allclose(fmu, shipped[k], rtol=1e-15, atol=1e-28, err_msg=k)


def test_update_defaults_refuses_a_run_that_did_not_converge(claims_fmus, tmp_path):
    """Aimed at the tracked file itself (no --defaults-file): it must stay byte-unchanged."""
    before = idf.DEFAULTS_FILE.read_bytes()
    try:
        proc = quadfmu("identify", "--t1", "2", "--max-iter", "1", "--eps", "1e-12",
                       "--fmu-dir", claims_fmus, "--out", tmp_path / "out",
                       "--update-defaults", timeout=300)
        after = idf.DEFAULTS_FILE.read_bytes()
    finally:
        if idf.DEFAULTS_FILE.read_bytes() != before:
            idf.DEFAULTS_FILE.write_bytes(before)
    assert proc.returncode != 0, proc.stdout + proc.stderr
    assert "--update-defaults: not converged" in proc.stderr
    assert str(idf.DEFAULTS_FILE) in proc.stderr and "unchanged" in proc.stderr
    assert after == before
    assert "NOT converged after 1 iteration(s)" in proc.stdout


def test_update_defaults_rewrites_the_defaults_file_of_a_converged_run(claims_fmus, tmp_path):
    """A real (short, T1 = 3 s) identification that converges, written to a copy."""
    from controller_fmu.laws.mfismc import load_defaults

    help_text = quadfmu("identify", "--help").stdout
    assert "--defaults-file" in help_text
    target = tmp_path / "mfismc_defaults.json"
    target.write_bytes(idf.DEFAULTS_FILE.read_bytes())
    tracked = idf.DEFAULTS_FILE.read_bytes()
    proc = quadfmu("identify", "--t1", "3", "--fmu-dir", claims_fmus, "--out", tmp_path / "out",
                   "--update-defaults", "--defaults-file", target, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"rewrote {target}" in proc.stdout
    assert idf.DEFAULTS_FILE.read_bytes() == tracked
    written = load_defaults(target)
    ident = _json(tmp_path / "out" / "identified.json")
    for k in ("F1", "G"):  # exactly the run's result, in the shipped file's layout
        assert_allclose(written[k], ident[k], rtol=0, atol=0, err_msg=k)
    assert target.read_text() == idf.defaults_text(written["F1"], written["G"],
                                                   written["source"])
    assert "--update-defaults" in written["source"] and "converged after" in written["source"]
    # a different flight length gives a different identification: the file did change
    assert not np.allclose(written["G"], _json(idf.DEFAULTS_FILE)["G"], rtol=1e-6, atol=0)

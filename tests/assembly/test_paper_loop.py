"""The paper's closed loop (default assembly), 10 s, against the stored reference.

Guards the RMS figures between releases: a change of the flown result must be
intended and the reference regenerated (tests/data/make_paper_reference.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator import master, metrics
from orchestrator.experiments.common import PAPER_ASSEMBLY
from orchestrator.record import read_csv
from tests.conftest import DATA
from tests.data.make_paper_reference import COLUMNS, EVERY, T_END


@pytest.fixture(scope="module")
def paper_10s(built_fmus):
    fmu_dir = next(iter(built_fmus.values())).parent
    return master.run(PAPER_ASSEMBLY, t_end=T_END, fmu_dir=fmu_dir)


def test_matches_stored_reference(paper_10s):
    ref = read_csv(DATA / "paper_10s.csv")
    got = paper_10s[["time", *COLUMNS]][::EVERY]
    assert got.shape == ref.shape
    assert_allclose(got["time"], ref["time"], rtol=0, atol=1e-12)
    for c in COLUMNS:
        g, r = np.asarray(got[c], float), np.asarray(ref[c], float)
        assert np.array_equal(np.isnan(g), np.isnan(r)), c
        ok = ~np.isnan(r)
        assert_allclose(g[ok], r[ok], rtol=1e-7, atol=1e-9, err_msg=c)


def test_stable_no_saturation_after_1s_and_attitude_settles(paper_10s):
    m = metrics.compute(paper_10s, m=1.5)
    assert m["saturated_steps_after_1s"] == 0
    for a in ("phi", "theta", "psi"):
        assert m[f"max_abs_e{a}_after_2s"] <= 3e-3, a
    # the 10 s window includes the climb from z = 0.45 m to the circle's 1 m start
    assert m["rms_ex"] < 0.03 and m["rms_ey"] < 0.03 and m["rms_ez"] < 0.1


def test_record_rows_follow_spec7(paper_10s):
    t = paper_10s["time"]
    assert len(t) == 10_001 and t[0] == 0.0 and t[-1] == T_END
    assert np.isnan(paper_10s["position.T"][-1]) and np.isfinite(paper_10s["plant.x"][-1])
    # the t0 command (row 0) is computed from the t0 states, not the t0 placeholder m_nom g
    assert paper_10s["position.T"][0] != pytest.approx(1.5 * 9.81)

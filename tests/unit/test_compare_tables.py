"""The comparison's table writer and attitude figures of merit on small known inputs.

Pure Python: no FMU is built or flown.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.study.compare import (
    CompareOptions,
    attitude_summary,
    jobs_for,
    markdown_table,
    mean_sd,
    overshoot,
    ranking,
    settling_time,
    steady_state_error,
    write_table,
)

# --------------------------------------------------------------------------- write_table

ROWS = [
    {"name": "a", "n": 3, "x": (0.125, 0.0625), "y": 1.0 / 3.0},
    {"name": "b|c", "n": 1, "x": (2.0, None), "y": math.nan, "z": None},
]


def test_write_table_csv_keeps_full_precision_and_splits_mean_sd(tmp_path):
    write_table(ROWS, tmp_path / "t.csv", tmp_path / "t.md")
    assert (tmp_path / "t.csv").read_text() == (
        "name,n,x,x_sd,y,z\n"
        "a,3,0.125,0.0625,0.3333333333333333,\n"
        "b|c,1,2.0,,nan,\n"
    )


def test_write_table_markdown_formats_and_escapes(tmp_path):
    write_table(ROWS, tmp_path / "t.csv", tmp_path / "t.md", title="T", notes=["note 1"],
                fmt=".3g", headers={"x": "X [m]", "n": "|n|"})
    assert (tmp_path / "t.md").read_text() == (
        "# T\n"
        "\n"
        "| name | \\|n\\| | X [m] | y | z |\n"
        "|---|---|---|---|---|\n"
        "| a | 3 | 0.125 ± 0.062 | 0.333 |  |\n"
        "| b\\|c | 1 | 2 | n/a |  |\n"
        "\n"
        "note 1\n"
    )


def test_write_table_column_selection_and_order(tmp_path):
    write_table(ROWS, tmp_path / "t.csv", tmp_path / "t.md", columns=("y", "name"))
    assert (tmp_path / "t.csv").read_text() == "y,name\n0.3333333333333333,a\nnan,b|c\n"
    assert markdown_table(ROWS, ("n",)) == "| n |\n|---|\n| 3 |\n| 1 |\n"


def test_write_table_leaves_no_temporary_files(tmp_path):
    write_table(ROWS, tmp_path / "t.csv", tmp_path / "t.md")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.md"]


def test_mean_sd_and_ranking():
    assert mean_sd([1.0, 2.0, 3.0]) == (2.0, 1.0)
    assert mean_sd([4.0]) == (4.0, None)
    m, s = mean_sd([])
    assert math.isnan(m) and s is None
    assert ranking({"a": 0.3, "b": math.nan, "c": 0.1, "d": 0.2}) == ["c", "d", "a", "b"]


# --------------------------------------------------------------------------- settling, overshoot


def test_settling_time_of_an_exponential_decay():
    tau, dt = 0.5, 1e-4
    t = np.arange(0.0, 5.0, dt)
    e = 0.1 * np.exp(-t / tau)
    # |e| <= 2 % of e(0) from t = tau ln 50 on
    assert_allclose(settling_time(t, e, 0.02), tau * math.log(50.0), atol=dt)
    # the floor wins when it is wider: 10 % band -> tau ln 10
    assert_allclose(settling_time(t, e, 0.02, floor=0.01), tau * math.log(10.0), atol=dt)


def test_settling_time_is_relative_to_the_first_sample_and_ignores_nan():
    t = np.array([10.0, 10.1, 10.2, 10.3, 10.4, 10.5])
    e = np.array([1.0, 0.5, -0.03, 0.01, math.nan, 0.0])
    assert_allclose(settling_time(t, e, 0.02), 0.3, rtol=0, atol=1e-12)


def test_settling_time_never_and_always():
    t = np.linspace(0.0, 1.0, 11)
    assert math.isnan(settling_time(t, np.full(11, 0.5) - 0.4 * (t > 0), 0.02))  # stays 0.1
    assert settling_time(t, np.full(11, 1e-4), 0.0, floor=1e-3) == 0.0


def test_overshoot_on_known_signals():
    assert overshoot([1.0, 0.5, -0.2, 0.1, 0.0]) == (0.2, 20.0)
    ov, pct = overshoot([-0.1, -0.02, 0.05, 0.0])
    assert_allclose((ov, pct), (0.05, 50.0), rtol=1e-12)
    assert overshoot([0.3, 0.2, 0.0]) == (0.0, 0.0)  # monotone: no overshoot
    ov, pct = overshoot([0.0, 0.2, -0.3])
    assert ov == 0.3 and math.isnan(pct)


def test_overshoot_of_a_second_order_step_response():
    zeta, wn = 0.3, 5.0
    t = np.linspace(0.0, 6.0, 60001)
    wd = wn * math.sqrt(1 - zeta**2)
    # error of a unit step response: e = exp(-zeta wn t)(cos wd t + zeta/sqrt(1-zeta^2) sin wd t)
    e = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                   * np.sin(wd * t))
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    ov, pct = overshoot(e)
    assert_allclose(ov, expected, rtol=1e-6)
    assert_allclose(pct, 100 * expected, rtol=1e-6)


def test_steady_state_error_is_the_mean_abs_over_the_window():
    t = np.linspace(0.0, 10.0, 101)
    e = np.where(t >= 8.0, -0.2, 5.0)
    assert_allclose(steady_state_error(t, e, 2.0), 0.2, rtol=1e-12)


def test_attitude_summary_units():
    t = np.linspace(0.0, 30.0, 30001)
    errs = {"phi": 0.1 * np.exp(-t), "theta": -0.05 * np.exp(-2 * t),
            "psi": np.full_like(t, 0.01)}
    s = attitude_summary(t, errs, frac=0.02, floor=5e-4, window=20.0)
    assert_allclose(s["phi"]["e0_deg"], math.degrees(0.1))
    assert_allclose(s["phi"]["settling_s"], math.log(50.0), atol=2e-3)
    assert_allclose(s["theta"]["settling_s"], math.log(0.05 / 1e-3) / 2, atol=2e-3)
    assert s["phi"]["overshoot_deg"] == 0.0
    assert math.isnan(s["psi"]["settling_s"])  # a constant error never settles
    assert_allclose(s["psi"]["steady_state_deg"], math.degrees(0.01))
    assert_allclose(s["theta"]["max_abs_after_2s_deg"], math.degrees(0.05 * math.exp(-4)),
                    rtol=1e-3)


def test_attitude_summary_amplitude_of_an_error_that_never_settles():
    t = np.linspace(0.0, 100.0, 100001)
    e = {"phi": 0.01 * np.sin(2 * np.pi * t / 7.0), "theta": np.where(t < 80.0, 1.0, 0.002),
         "psi": np.zeros_like(t)}
    s = attitude_summary(t, e, window=20.0)
    assert_allclose(s["phi"]["max_abs_last_deg"], math.degrees(0.01), rtol=1e-6)
    assert_allclose(s["phi"]["steady_state_deg"], math.degrees(0.01) * 2 / np.pi, rtol=2e-2)
    assert_allclose(s["theta"]["max_abs_last_deg"], math.degrees(0.002), rtol=1e-12)
    assert s["psi"]["max_abs_last_deg"] == 0.0


# --------------------------------------------------------------------------- the study plan


def test_jobs_cover_every_controller_with_the_same_attitude_loop():
    jobs = jobs_for(CompareOptions(out="x", seeds=2))
    table = [j for j in jobs if j.group == "table"]
    assert sorted({j.key for j in table}) == ["asmc-active", "asmc-paper", "bs", "pid", "smc"]
    assert {j.attitude for j in table} == {"mfismc"}
    assert [j.flight.params["position.seed"] for j in table if j.key == "asmc-active"] == [0, 1]
    assert [j.attitude for j in jobs if j.group == "attitude"] == ["pid"]
    assert all("plant.noise_std" not in j.flight.params for j in jobs)
    flights = {(j.flight.position, j.flight.attitude, tuple(sorted(j.flight.params.items())))
               for j in jobs}
    assert len(flights) == len(jobs)  # no flight twice


def test_jobs_of_the_mass_and_noise_cases():
    jobs = jobs_for(CompareOptions(out="x", seeds=1, scenario="mass-20", noise=True))
    assert all(j.flight.params["position.m_nom"] == 1.2 for j in jobs)
    off = [j for j in jobs if j.key == "asmc-active-noadapt"]
    assert len(off) == 1 and off[0].flight.params["position.adapt"] == 0
    noise = [j for j in jobs if j.group == "noise"]
    assert sorted(j.attitude for j in noise) == ["mfismc", "pid"]
    assert all(j.flight.params["plant.noise_std"] == 0.005 for j in noise)


@pytest.mark.parametrize("bad", [{"scenario": "mass-30"}, {"seeds": 0}, {"ss_window": 0.0}])
def test_bad_options_raise(bad):
    with pytest.raises(ValueError):
        CompareOptions(out="x", **bad)

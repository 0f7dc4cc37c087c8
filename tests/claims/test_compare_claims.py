"""docs/experiments.md, Table 2 and the attitude comparison, measured: every figure stated.

Runs the section's commands as a user would, once each (module fixtures; both at the
``--seeds`` default, 3, which is what the page's "mean over RBF seeds 0–2" and its
mass-20 figures are: with seed 0 alone F̂_z is 2.45, not 2.44):

* ``quadfmu compare --noise`` (12 flights of 100 s), read from ``table2.csv``,
  ``attitude.csv``, ``noise.csv`` and ``table2.md``;
* ``quadfmu compare --scenario mass-20`` (11 flights), read from ``table2.csv`` and
  ``table2.md``.
"""

from __future__ import annotations

import csv
import math
import re

import pytest

from .conftest import held_in, quadfmu

#: the figures of this module are stated in docs/experiments.md, Results measured here
assert_rounds_to = held_in("docs/experiments.md")

pytestmark = [pytest.mark.claims, pytest.mark.slow]

AXES = ("x", "y", "z")
ANGLES = ("phi", "theta", "psi")
G, M_PLANT, M_NOM = 9.81, 1.5, 1.2

#: the page's Table 2: label in table2.csv -> (ours e_x, e_y, e_z; the paper's, or None)
TABLE2 = {
    "ASMC, preset paper": (("0.00528", "0.00674", "0.02627"), ("0.02491", "0.01759", "0.06690")),
    "ASMC, preset active": (("0.00366", "0.00446", "0.02622"), None),
    "PID": (("0.00246", "0.00252", "0.02744"), ("0.03522", "0.05027", "0.14620")),
    "BS": (("0.00257", "0.00308", "0.03190"), ("0.03105", "0.03402", "0.18530")),
    "SMC": (("0.00205", "0.00184", "0.02794"), ("0.03095", "0.02819", "0.07410")),
}
#: rows of the page's "our errors are 0.05–0.4 times the paper's" (the ranked four)
RANKED = ("ASMC, preset paper", "PID", "BS", "SMC")


def _csv(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _by(rows, *keys) -> dict:
    return {tuple(r[k] for k in keys) if len(keys) > 1 else r[keys[0]]: r for r in rows}


def _f(row, col) -> float:
    return float(row[col])


@pytest.fixture(scope="module")
def nominal(claims_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare_noise")
    proc = quadfmu("compare", "--noise", "--fmu-dir", claims_fmus, "--out", out,
                   "--workers", "2", timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {"table2": _by(_csv(out / "table2.csv"), "controller"),
            "attitude": _by(_csv(out / "attitude.csv"), "attitude controller", "angle"),
            "noise": _by(_csv(out / "noise.csv"), "attitude controller", "angle"),
            "md": (out / "table2.md").read_text(encoding="utf-8")}


@pytest.fixture(scope="module")
def mass20(claims_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare_mass20")
    proc = quadfmu("compare", "--scenario", "mass-20", "--fmu-dir", claims_fmus, "--out", out,
                   "--workers", "2", timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {"table2": _by(_csv(out / "table2.csv"), "controller"),
            "md": (out / "table2.md").read_text(encoding="utf-8")}


# --------------------------------------------------------------------------- Table 2


@pytest.mark.parametrize("label", list(TABLE2))
def test_table2_row(nominal, label):
    row = nominal["table2"][label]
    ours, paper = TABLE2[label]
    assert int(row["failed"]) == 0
    assert int(row["runs"]) == (3 if label.startswith("ASMC") else 1)  # RBF seeds 0–2
    for a, stated in zip(AXES, ours, strict=True):
        assert_rounds_to(_f(row, f"rms_e{a}"), stated, f"{label} RMS e_{a} [m]")
    for i, a in enumerate(AXES):
        cell = row[f"paper_rms_e{a}"]
        if paper is None:
            # the active preset is the same proposed controller: the verb repeats the
            # paper's proposed column beside it (the page leaves it out)
            assert cell == nominal["table2"]["ASMC, preset paper"][f"paper_rms_e{a}"]
        else:
            assert_rounds_to(float(cell), paper[i], f"the paper's {label} e_{a} (bracketed)")


def test_paper_preset_network_is_inert(nominal):
    row = nominal["table2"]["ASMC, preset paper"]
    assert_rounds_to(_f(row, "fhat_max_abs"), "0.005", "max |F̂| of the paper preset [m/s²]")
    assert "max |F̂| after 1 s = 0.005 m/s²" in nominal["md"]


def test_our_errors_against_the_papers(nominal):
    t2 = nominal["table2"]
    ratios = [_f(t2[k], f"rms_e{a}") / _f(t2[k], f"paper_rms_e{a}") for k in RANKED for a in AXES]
    assert_rounds_to(min(ratios), "0.05", "smallest ratio of our errors to the paper's")
    assert_rounds_to(max(ratios), "0.4", "largest ratio of our errors to the paper's")
    # the verb's report states the same range (at two digits)
    m = re.search(r"Our RMS errors are ([\d.]+)–([\d.]+) times the paper's", nominal["md"])
    assert m, "table2.md does not state the ratio range"
    assert (m.group(1), m.group(2)) == (f"{min(ratios):.2g}", f"{max(ratios):.2g}")


def test_ranking_differs_and_ez_best_is_the_proposed(nominal):
    t2 = nominal["table2"]
    prop = t2["ASMC, preset paper"]
    for a in ("x", "y"):  # "on e_x and e_y all three baselines beat it"
        assert all(_f(t2[b], f"rms_e{a}") < _f(prop, f"rms_e{a}") for b in ("PID", "BS", "SMC"))
    # "on e_z the proposed controller is best, as in the paper"
    assert all(_f(prop, "rms_ez") < _f(t2[b], "rms_ez") for b in ("PID", "BS", "SMC"))
    assert "Our ranking differs from the paper's" in nominal["md"]


# --------------------------------------------------------------------------- attitude


def test_mfismc_settles_in_half_to_0_7_s(nominal):
    s = [_f(nominal["attitude"][("MFISMC", a)], "settling_s") for a in ANGLES]
    assert_rounds_to(min(s), "0.5", "fastest MFISMC settling [s]")
    assert_rounds_to(max(s), "0.7", "slowest MFISMC settling [s]")


def test_mfismc_overshoot(nominal):
    att = nominal["attitude"]
    for a in ("phi", "theta"):
        assert_rounds_to(_f(att[("MFISMC", a)], "overshoot_pct"), "3", f"MFISMC {a} overshoot [%]")
    # the page says "about 3 % overshoot" for all three; ψ has essentially none
    assert_rounds_to(_f(att[("MFISMC", "psi")], "overshoot_pct"), "0.007",
                     "MFISMC psi overshoot [%] (measured; the page: about 3)")


def test_mfismc_steady_state_error(nominal):
    for a, stated in zip(ANGLES, ("0.04", "0.04", "3e-5"), strict=True):
        assert_rounds_to(_f(nominal["attitude"][("MFISMC", a)], "steady_state_deg"), stated,
                         f"MFISMC {a} steady-state error [°]")


def test_attitude_pid_settling_and_residual_errors(nominal):
    att = nominal["attitude"]
    assert_rounds_to(_f(att[("PID", "phi")], "settling_s"), "82", "attitude PID phi settling [s]")
    for a in ("theta", "psi"):  # never settles: n/a (NaN) in the verb's table
        assert math.isnan(_f(att[("PID", a)], "settling_s")), a
    th = att[("PID", "theta")]
    # the page: "a 0.3–0.5° oscillation"; measured over the last 20 s: amplitude 0.56°
    # (the same from 10 s on), mean |e| 0.28°
    assert_rounds_to(_f(th, "max_abs_last_deg"), "0.56",
                     "attitude PID theta oscillation amplitude, last 20 s [°]")
    assert_rounds_to(_f(th, "steady_state_deg"), "0.28",
                     "attitude PID theta mean |e|, last 20 s [°]")
    ps = att[("PID", "psi")]
    assert_rounds_to(_f(ps, "max_abs_last_deg"), "2.4", "attitude PID psi ramp error [°]")
    assert_rounds_to(_f(ps, "max_abs_after_2s_deg"), "2.4", "attitude PID psi max error [°]")


def test_attitude_pid_overshoot(nominal):
    for a, stated in zip(ANGLES, ("41", "125", "45"), strict=True):
        assert_rounds_to(_f(nominal["attitude"][("PID", a)], "overshoot_pct"), stated,
                         f"attitude PID {a} overshoot [%]")


@pytest.mark.parametrize("ctrl, stated", [("MFISMC", ("0.18", "0.18", "0.05")),
                                          ("PID", ("0.27", "1.86", "2.39"))])
def test_noise_max_errors_after_2s(nominal, ctrl, stated):
    for a, s in zip(ANGLES, stated, strict=True):
        row = nominal["noise"][(ctrl, a)]
        assert row["failed"] == ""
        assert_rounds_to(_f(row, "max_abs_after_2s_deg"), s,
                         f"{ctrl} {a} max error after 2 s with noise [°]")


# --------------------------------------------------------------------------- mass-20


def test_mass20_active_network_learns_the_missing_hover_force(mass20):
    act = mass20["table2"]["ASMC, preset active"]
    fz = _f(act, "fhat_z_tail_mean")
    assert_rounds_to(fz, "2.44", "F̂_z learned by the active network [m/s²]")
    need = G * (M_PLANT / M_NOM - 1.0)
    assert_rounds_to(100 * fz / need, "100", "F̂_z as a share of what hover needs [%]")
    assert "learned F̂_z = 2.44 m/s² (mean over the last 20 s, 100 % of the need)" in mass20["md"]


def test_mass20_ez_adaptation_off_on_and_paper_preset(mass20):
    t2 = mass20["table2"]
    assert all(int(r["failed"]) == 0 for r in t2.values())
    off = t2["ASMC, preset active, adapt = 0"]
    assert_rounds_to(_f(off, "rms_ez"), "0.0487", "mass-20 e_z, adaptation off [m]")
    assert_rounds_to(_f(t2["ASMC, preset active"], "rms_ez"), "0.0286",
                     "mass-20 e_z, active network [m]")
    assert_rounds_to(_f(t2["ASMC, preset paper"], "rms_ez"), "0.0487",
                     "mass-20 e_z, paper preset [m]")

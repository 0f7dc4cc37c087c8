"""docs/experiments.md, Baseline tuning, measured: the committed gains re-flown; the verb.

The committed ``src/controller_fmu/data/baseline_gains.json`` records, per baseline, the
tuning-flight scores of its placeholders and of its best admissible gains (section
``tuning``). Here the committed gains (and the placeholders) are flown again on the
page's tuning flight (the upward spiral of ``TUNING_FLIGHT``, 15 s and 30 s, MFISMC
attitude loop) and on the 1 m hover-step check, with the code of
``orchestrator/study/tune_baselines/``, on a fresh build; the recorded J values
and the page's BS 0.0642 → 0.0602 m, SMC 0.0614 → 0.0463 m must come out.

The PID's committed gains are its placeholders ("PID keeps its placeholders"), and they
do **not** pass the hover check: a rotor saturates in 180 steps, all in the first 0.62 s
of the 1 m step. The record says so and the test holds it; the page's "every candidate
must first pass" is true of the candidates, not of the placeholders the never-detune
rule falls back to (their score is the tuning flight alone).

Then ``quadfmu tune-baselines`` runs end to end once with reduced options (PID only,
grid {1}, one Nelder–Mead flight per knob, 3 s horizon) into a temp folder.
"""

from __future__ import annotations

import hashlib
import json
import re

import pytest
from numpy.testing import assert_allclose

from orchestrator.study import tune_baselines as tb
from orchestrator.study.executor import Executor

from .conftest import held_in, quadfmu

#: the figures of this module are stated in docs/experiments.md, Results measured here
assert_rounds_to = held_in("docs/experiments.md")

pytestmark = [pytest.mark.claims, pytest.mark.slow]

T_END = 15.0  # the page: "15 s"
#: the recorded J and RMS values are rounded to 7 decimals (tune_baselines.run)
REC_ATOL = 1e-7
#: the page: law -> (J placeholders, J tuned) [m]
STATED_J = {"bs": ("0.0642", "0.0602"), "smc": ("0.0614", "0.0463")}


def _sets(doc):
    """Distinct gain sets to fly: (law, "placeholder"|"committed") -> gains."""
    out = {}
    for law in tb.LAWS:
        out[(law, "placeholder")] = tb.placeholders(law)
        if doc["gains"][law] != tb.placeholders(law):
            out[(law, "committed")] = doc["gains"][law]
    return out


@pytest.fixture(scope="module")
def committed():
    doc = json.loads(tb.GAINS_FILE.read_text(encoding="utf-8"))
    assert "tuning" in doc, "baseline_gains.json has no `tuning` section: nothing backs the gains"
    assert set(doc["tuning"]) == set(tb.LAWS) and set(doc["gains"]) == set(tb.LAWS)
    return doc


@pytest.fixture(scope="module")
def reflown(committed, claims_fmus):
    """Every distinct committed/placeholder set: raw score on 15 s and 30 s, and the check."""
    fd = str(claims_fmus)
    sets = _sets(committed)
    keys = list(sets)
    # per set: the raw score on 15 s and 30 s, and the check (evaluate with the check
    # before a one-step tuning flight)
    jobs = [(law, sets[(law, which)], t, fd, ck) for law, which in keys
            for t, ck in ((T_END, False), (2 * T_END, False), (1e-3, True))]
    with Executor(workers=2) as ex:  # the verbs' own executor (a two-worker LocalCluster)
        res = ex.map(tb.evaluate, jobs)
    out = {}
    for i, k in enumerate(keys):
        out[k] = {"J": res[3 * i], "J2x": res[3 * i + 1], "check": res[3 * i + 2]["check"]}
    for law in tb.LAWS:  # the PID's committed gains are its placeholders
        out.setdefault((law, "committed"), out[(law, "placeholder")])
    return out


@pytest.mark.parametrize("law", tb.LAWS)
def test_recorded_placeholder_scores_reproduce(committed, reflown, law):
    rec, r = committed["tuning"][law], reflown[(law, "placeholder")]
    assert r["J"]["failed"] is None and r["J2x"]["failed"] is None
    assert_allclose(r["J"]["J"], rec["J_placeholder"], rtol=0, atol=REC_ATOL)
    assert_allclose(r["J2x"]["J"], rec["J_placeholder_2x"], rtol=0, atol=REC_ATOL)
    assert_allclose([r["J"][f"rms_e{a}"] for a in "xyz"], rec["rms_placeholder"], rtol=0,
                    atol=REC_ATOL)


@pytest.mark.parametrize("law", [law for law in tb.LAWS if law != "pid"])
def test_recorded_tuned_scores_reproduce(committed, reflown, law):
    rec, r = committed["tuning"][law], reflown[(law, "committed")]
    assert rec["choice"] == "tuned"
    assert r["J"]["failed"] is None and r["J2x"]["failed"] is None
    assert_allclose(r["J"]["J"], rec["J_tuned"], rtol=0, atol=REC_ATOL)
    assert_allclose(r["J2x"]["J"], rec["J_tuned_2x"], rtol=0, atol=REC_ATOL)
    assert_allclose([r["J"][f"rms_e{a}"] for a in "xyz"], rec["rms_tuned"], rtol=0,
                    atol=REC_ATOL)
    # never detune: the tuned set beats the placeholders on both horizons
    ph = reflown[(law, "placeholder")]
    assert r["J"]["J"] < ph["J"]["J"] and r["J2x"]["J"] < ph["J2x"]["J"]


@pytest.mark.parametrize("law", list(STATED_J))
def test_readme_tuning_result(reflown, law):
    before, after = STATED_J[law]
    assert_rounds_to(reflown[(law, "placeholder")]["J"]["J"], before, f"{law} J placeholders [m]")
    assert_rounds_to(reflown[(law, "committed")]["J"]["J"], after, f"{law} J tuned [m]")


def test_pid_keeps_its_placeholders(committed, reflown):
    rec = committed["tuning"]["pid"]
    assert committed["gains"]["pid"] == tb.placeholders("pid")
    assert rec["choice"] == "placeholders kept (not beaten)"
    # the best admissible set the run found (not committed, so not re-flown here) lost
    assert rec["J_tuned"] > rec["J_placeholder"] and rec["tuned_check"] == "passed"


@pytest.mark.parametrize("law", tb.LAWS)
def test_hover_check_of_the_committed_and_placeholder_sets(committed, reflown, law):
    rec = committed["tuning"][law]
    ph = reflown[(law, "placeholder")]["check"]
    assert (ph["failed"] or "passed") == rec["placeholder_check"]
    ck = reflown[(law, "committed")]["check"]
    assert ck["dist"] < tb.CHECK_TOL  # every committed set arrives within 5 cm
    if law == "pid":
        # the committed PID set is its placeholders: a rotor saturates (in the step's
        # first 0.62 s), as recorded; the page's "every candidate must pass" does not
        # hold for the placeholders the never-detune rule keeps
        assert not ck["ok"] and ck["saturated"] == 180
    else:
        assert ck["ok"] and ck["saturated"] == 0 and rec["tuned_check"] == "passed"


# --------------------------------------------------------------------------- the verb


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def small_run(claims_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("tune_baselines")
    before = _digest(tb.GAINS_FILE)
    proc = quadfmu("tune-baselines", "--baselines", "pid", "--grid", "1", "--fev-per-knob", "1",
                   "--t-end", "3", "--workers", "2", "--fmu-dir", claims_fmus, "--out", out,
                   timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, proc, before


def test_tune_baselines_end_to_end(small_run):
    out, proc, before = small_run
    assert _digest(tb.GAINS_FILE) == before  # no --update-defaults: committed file untouched
    for f in ("tuning.md", "tuning.json", "baseline_gains.json", "convergence.png"):
        assert (out / f).is_file(), f
    res = json.loads((out / "tuning.json").read_text(encoding="utf-8"))
    assert res["options"]["grid"] == [1.0] and res["options"]["t_end"] == 3.0
    assert res["updated_defaults"] is False
    s = res["summary"]["pid"]
    assert len(res["grid"]["pid"]) == 1 and len(res["nelder_mead"]["pid"]) == len(tb.KNOBS["pid"])
    assert s["evaluations"] == 1 + len(tb.KNOBS["pid"])
    # the never-detune rule: kept unless beaten on both horizons
    beaten = s["J_tuned"] < s["J_placeholder"] and s["J_tuned_2x"] <= s["J_placeholder_2x"]
    assert s["choice"] == ("tuned" if beaten else "placeholders kept (not beaten)")
    assert not beaten  # a 3 s horizon and 9 flights do not beat the placeholders
    assert res["gains"]["pid"] == tb.placeholders("pid")
    assert s["placeholder_check"] == "check step: a rotor saturated in 180 steps"
    written = json.loads((out / "baseline_gains.json").read_text(encoding="utf-8"))
    assert written["gains"]["pid"] == tb.placeholders("pid")
    assert written["tuning"]["pid"]["choice"] == s["choice"]
    md = (out / "tuning.md").read_text(encoding="utf-8")
    assert "placeholders kept unless beaten (raw score) on both horizons" in md
    assert re.search(r"\| pid \| [\d.]+ \| [\d.]+ \| [\d.]+ \| [\d.]+ \| .* \| "
                     r"placeholders kept \(not beaten\) \|", md)
    assert "kept by the never-detune rule, do not pass the stability check" in md
    assert "The committed file was not changed" in md
    assert "pid: J 0.1" in proc.stdout and "placeholders kept (not beaten)" in proc.stdout
